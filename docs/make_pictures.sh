#!/usr/bin/env bash
# Regenerate the pictures in docs/img with the tool itself (run from anywhere, in the venv).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
ex="$here/../examples"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
tiarapost compile "$ex/five_axis.ngc" -o five_axis.mcap > /dev/null
tiarapost plot five_axis.mcap -o "$here/img/profiles-five_axis.png" --machine "$here/../tiarapost/machine/data/tiara.toml"
tiarapost compile "$ex/circle.ngc" -o circle.mcap > /dev/null
tiarapost play circle.mcap --log circle-run.mcap > /dev/null
tiarapost plot circle-run.mcap -o "$here/img/run-log-circle.png"
tiarapost workspace --step 20 --plot "$here/img/workspace.png" > /dev/null
tiarapost workspace --orientations 30:10:45 --step 40 --part -150 -150 2150 150 150 2250 \
    --plot "$here/img/atlas.png" > /dev/null
