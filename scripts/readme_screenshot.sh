#!/usr/bin/env bash
# Remakes docs/images/demo_viewer.png, the README's picture: a fresh `test3r demo`, then the viewer's
# browser tests with the comparison page of the demo's in-domain scene, whose screenshot they
# save. Needs a build (setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
build/test3r demo --out "$out/demo" --scenes in-domain >/dev/null
TEST3R_DEMO_PAGE=$out/demo/in_domain/index.html TEST3R_DEMO_SCREENSHOT=$PWD/docs/images/demo_viewer.png \
  bash viewer/test/run_browser_tests.sh build/test3r_viewer_test_pages "$out/pages"
echo "wrote docs/images/demo_viewer.png"
