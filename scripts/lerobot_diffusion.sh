#!/usr/bin/env bash
# The reference a user would pick instead of dexvil's diffusion policy: LeRobot's own DiffusionPolicy (its
# current release, lerobot 0.6.1, which needs Python ≥ 3.12), trained by LeRobot's own `lerobot-train` on
# dexvil's LeRobot export of the 10 demonstrations `dexvil reproduce few-demo` trains seed 0's students on, and
# scored by dexvil's evaluation as a run of that sweep (scripts/lerobot_diffusion.py). Not part of `make test`.
#
#   bash scripts/lerobot_diffusion.sh TASK FEW_OUT [--down-dims 64,128,256 --workers 2]
#
# FEW_OUT is the few-demo sweep's --out; the run goes to FEW_OUT/few-demo/TASK/lerobot-diffusion/seed0 and
# resumes when rerun. The side venv (${LEROBOT6_VENV:-/tmp/lerobot6-venv}, ~7 GB: torch's CUDA wheel) is built
# once with $PYTHON312: lerobot with its training and diffusion extras and dexvil's requirements but its torch pin
# (lerobot 0.6.1 needs torch < 2.12); dexvil itself is this checkout's source, on PYTHONPATH, so one venv serves
# every checkout.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TASK="${1:?usage: lerobot_diffusion.sh TASK FEW_OUT [options of scripts/lerobot_diffusion.py]}"
FEW="${2:?usage: lerobot_diffusion.sh TASK FEW_OUT [options of scripts/lerobot_diffusion.py]}"
shift 2
VENV="${LEROBOT6_VENV:-/tmp/lerobot6-venv}"
PYTHON312="${PYTHON312:-/root/.pyenv/versions/3.12.1/bin/python}"
DEXVIL_REQUIREMENTS=(
    "mujoco>=4.0.1,<4.1" "gymnasium>=1.4,<1.5" "gymnasium-robotics>=1.4.2,<1.5" "h5py>=3.10" "safetensors>=0.4"
    "tqdm>=4.66" "imageio>=2.34" "imageio-ffmpeg>=0.5" "matplotlib>=3.8"
)
WANTED="lerobot[training,diffusion]==0.6.1 ${DEXVIL_REQUIREMENTS[*]}"

build() {  # pip's output goes to $VENV/pip.log
    pip() { "$VENV/bin/pip" install "$@" >> "$VENV/pip.log" 2>&1 || { tail -20 "$VENV/pip.log"; exit 1; }; }
    pip "lerobot[training,diffusion]==0.6.1" "${DEXVIL_REQUIREMENTS[@]}"
}
# shellcheck source=side_venv.sh
source "$ROOT/scripts/side_venv.sh"
side_venv lerobot-diffusion "$VENV" "$WANTED" build "$PYTHON312"

export MUJOCO_GL="${MUJOCO_GL:-egl}"
PYTHONPATH="$ROOT/src" "$VENV/bin/python" "$ROOT/scripts/lerobot_diffusion.py" --task "$TASK" --sweep "$FEW" "$@"
