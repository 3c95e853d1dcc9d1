// Validates glTF files with the Khronos glTF-Validator and prints one JSON line per
// file: {"file", "errors", "warnings", "infos", "messages"}. Exit code 1 when any file
// has errors or warnings.
import fs from "node:fs";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

let bad = false;
for (const file of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
    maxIssues: 50,
  });
  const { numErrors, numWarnings, numInfos, messages } = report.issues;
  console.log(JSON.stringify({
    file,
    errors: numErrors,
    warnings: numWarnings,
    infos: numInfos,
    messages: messages.map((m) => `${m.code} ${m.pointer ?? ""}: ${m.message}`),
  }));
  if (numErrors > 0 || numWarnings > 0) bad = true;
}
process.exit(bad ? 1 : 0);
