//! The planners shipped with cams: one per category, trained by the project's own
//! `cams train` on its procedural demonstrations (each model's command, data seeds and
//! final losses are in `assets/models/<category>.train.json`), compiled into the library
//! so that an engine embedding cams needs no files at run time.

use std::path::Path;

use burn::config::Config;
use cams_core::object::Category;

use crate::{Planner, PlannerConfig, PlannerError};

/// One shipped model: its configuration (JSON) and burnpack weights.
struct Shipped {
    name: &'static str,
    config: &'static str,
    weights: &'static [u8],
}

macro_rules! shipped {
    ($name:literal) => {
        Shipped {
            name: $name,
            config: include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../assets/models/",
                $name,
                ".json"
            )),
            weights: include_bytes!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../assets/models/",
                $name,
                ".bpk"
            )),
        }
    };
}

fn model_of(category: Category) -> Shipped {
    match category {
        Category::Laptop => shipped!("laptop"),
        Category::Bucket => shipped!("bucket"),
        Category::Scissors => shipped!("scissors"),
        Category::Pliers => shipped!("pliers"),
        Category::Kettle => shipped!("kettle"),
    }
}

/// The shipped planner of `category`.
pub fn planner(category: Category) -> Result<Planner, PlannerError> {
    let model = model_of(category);
    let origin = format!("assets/models/{}", model.name);
    let config = PlannerConfig::load_binary(model.config.as_bytes()).map_err(|e| PlannerError::File {
        path: format!("{origin}.json").into(),
        message: e.to_string(),
    })?;
    Planner::from_bytes(config, model.weights, Path::new(&format!("{origin}.bpk")))
}
