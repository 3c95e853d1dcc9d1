#!/usr/bin/env bash
# Renders frames of a cams .glb with three.js in headless Chromium:
#   tools/render/render_frames.sh result.glb out-prefix t1 [t2 ...]   (times in seconds)
# writes out-prefix-<t>.png. Needs `apt-get install chromium` and `npm ci --prefix tools/render`.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
glb=$(realpath "$1"); prefix=$2; shift 2
profile=$(mktemp -d)
for t in "$@"; do
  chromium --headless --no-sandbox --disable-gpu-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \
    --allow-file-access-from-files --disable-background-networking --disable-component-update --disable-sync \
    --no-first-run --user-data-dir="$profile" --window-size=800,600 --virtual-time-budget=20000 \
    --screenshot="$prefix-$t.png" "file://$here/frame.html?glb=$glb&t=$t" 2>/dev/null
done
rm -rf "$profile"
