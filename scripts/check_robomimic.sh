#!/usr/bin/env bash
# Proof that robomimic (0.3.0) trains on a dexvil dataset and that dexvil's parallel held-out evaluation
# runs its checkpoint: collects 100 door demos at 64×64 with dexvil, trains robomimic's BC on them with
# robomimic's own train script (10 epochs × 100 gradient steps), evaluates the saved checkpoint on 100
# held-out episodes with `dexvil.jobs.evaluate.evaluate` (2 workers) and prints a table
# (scripts/check_robomimic.py); fails below 0.5 success. Not part of `make test`. Takes ~25 min on 2 busy
# CPU cores (collect ~2, train ~18, evaluate ~4), plus ~5 min the first time to build the side venv.
# Measured: 0.71 success [0.61, 0.79] on 100 held-out doors after 17.7 min of training.
#
# The demos are collected with action noise (σ 0.1; the labels stay the expert's clean actions): from
# noise-free demos robomimic's BC learnt to predict the expert from proprioception alone (another episode's
# images in place of its own barely changed its actions) and reached only 0.15-0.21 held-out success.
#
# usage: scripts/check_robomimic.sh [OUT]   (default OUT: ${TMPDIR:-/tmp}/dexvil-check-robomimic, kept: the
# dataset, robomimic's config, log and checkpoint; a rerun reuses the dataset and trains again)
#
# The side venv (${ROBOMIMIC_VENV:-/tmp/robomimic-venv}, ~5.5 GB: torch's CUDA wheel) is built once, outside
# the repo, with Python 3.11: torch 2.14.1, robomimic 0.3.0 with --no-deps (it declares egl_probe, a C
# extension only its robosuite/iGibson envs import, and imports six without declaring it) plus the
# requirements it imports, and dexvil without its torch pin (--no-deps) plus its other requirements, read
# from pyproject.toml.
set -euo pipefail

START="$(date +%s)"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-${TMPDIR:-/tmp}/dexvil-check-robomimic}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
VENV="${ROBOMIMIC_VENV:-/tmp/robomimic-venv}"
PYTHON311="${PYTHON311:-/root/.pyenv/versions/3.11.7/bin/python}"
EPISODES=100
ACTION_NOISE=0.1
# robomimic 0.3.0's install_requires (setup.py) less egl_probe, torch and torchvision (pinned below), + six.
ROBOMIMIC_REQUIREMENTS=(numpy h5py psutil tqdm termcolor tensorboard tensorboardX imageio imageio-ffmpeg
    matplotlib six)
mapfile -t DEXVIL_REQUIREMENTS < <("$PYTHON311" -c '
import re, sys, tomllib
with open(sys.argv[1], "rb") as file:
    requirements = tomllib.load(file)["project"]["dependencies"]
print("\n".join(r for r in requirements if re.split(r"[<>=!~;\[ ]", r)[0].lower() != "torch"))' \
    "$ROOT/pyproject.toml")
TORCH=(torch==2.14.1 torchvision==0.29.1)
WANTED="${TORCH[*]} robomimic==0.3.0 ${ROBOMIMIC_REQUIREMENTS[*]} dexvil ${DEXVIL_REQUIREMENTS[*]}"

build() {
    "$VENV/bin/pip" install --quiet "${TORCH[@]}"
    "$VENV/bin/pip" install --quiet --no-deps robomimic==0.3.0
    "$VENV/bin/pip" install --quiet --no-deps -e "$ROOT"
    "$VENV/bin/pip" install --quiet "${TORCH[@]}" "${ROBOMIMIC_REQUIREMENTS[@]}" "${DEXVIL_REQUIREMENTS[@]}"
    # robomimic's own step: a private macros file (it warns in every process that imports it without one).
    "$VENV/bin/python" -m robomimic.scripts.setup_macros > /dev/null
}
# shellcheck source=side_venv.sh
source "$ROOT/scripts/side_venv.sh"
side_venv check-robomimic "$VENV" "$WANTED" build

# The experts come from their public URLs, or from a local mirror named by DEXVIL_EXPERTS_URL (as for dexvil).
export MUJOCO_GL="${MUJOCO_GL:-egl}"

echo "== collecting $EPISODES door episodes at 64×64, action noise $ACTION_NOISE, into $OUT/door.hdf5" \
    "(an existing file is resumed)"
if ! "$ROOT/.venv/bin/dexvil" collect --task door --episodes "$EPISODES" --size 64 \
        --action-noise "$ACTION_NOISE" --out "$OUT/door.hdf5" > "$OUT/collect.log" 2>&1; then
    tail -n 20 "$OUT/collect.log" >&2
    exit 1
fi
tail -n 1 "$OUT/collect.log"
"$VENV/bin/python" "$ROOT/scripts/check_robomimic.py" "$OUT/door.hdf5" "$OUT" --epochs 10 --steps 100 \
    --episodes 100 --workers 2 --started "$START"
