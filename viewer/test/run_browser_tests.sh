#!/usr/bin/env bash
# CTest's viewer_browser: writes the test pages with PAGES_TOOL into OUT_DIR, then opens them in
# headless Chromium (viewer/test/browser.test.mjs). Exit 77 (CTest: skipped) with a message when
# node, Chromium or viewer/node_modules is missing; scripts/setup.sh installs all three.
# Usage: run_browser_tests.sh PAGES_TOOL OUT_DIR [TEST3R_CLI SMALL_CONFIG]: with the CLI, also a
# page written by `test3r reconstruct` (its count against scene.ply).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
chromium=${TEST3R_CHROMIUM:-/usr/bin/chromium}
skip() { echo "viewer_browser skipped: $1; scripts/setup.sh installs what it needs"; exit 77; }
command -v node >/dev/null || skip "node is not installed"
node -e 'process.exit(+process.versions.node.split(".")[0] >= 20 ? 0 : 1)' ||
  skip "node $(node --version) is older than 20, which playwright-core needs"
[ -x "$chromium" ] || skip "no Chromium at $chromium (set TEST3R_CHROMIUM or apt-get install chromium)"
[ -f "$here/../node_modules/playwright-core/package.json" ] || skip "viewer/node_modules is missing (npm ci --prefix viewer)"
rm -rf "$2"
"$1" "$2"
if [ $# -ge 4 ]; then
  "$3" sample-images --out "$2/photos" >/dev/null
  "$3" reconstruct --random-init "$4" --size 224 --niter 5 --threads 2 --dtype fp32 \
    --out "$2/reconstruction" "$2/photos/view1.png" "$2/photos/view2.png" >/dev/null
  export TEST3R_RECONSTRUCTION=$2/reconstruction
fi
export TEST3R_CHROMIUM=$chromium TEST3R_VIEWER_PAGES=$2
exec node --test-reporter=spec "$here/browser.test.mjs"
