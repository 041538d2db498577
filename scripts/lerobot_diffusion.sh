#!/usr/bin/env bash
# The reference a user would pick instead of dexvil's diffusion policy: LeRobot's own DiffusionPolicy (its
# current release, lerobot 0.6.1, which needs Python ≥ 3.12), trained by LeRobot's own `lerobot-train` on
# dexvil's LeRobot export of the 10 demonstrations `dexvil reproduce few-demo` trains seed 0's students on, and
# scored by dexvil's evaluation on the same test episodes (scripts/lerobot_diffusion.py). Not part of `make test`.
#
#   bash scripts/lerobot_diffusion.sh TASK FEW_OUT [--steps N --down-dims 256,512,1024 --episodes 200 ...]
#
# FEW_OUT is the few-demo sweep's --out: the demonstrations are FEW_OUT/few-demo/TASK/demos/seed0.hdf5 (collected
# here the way the sweep collects them when missing), the run goes to FEW_OUT/lerobot-diffusion/TASK/seed0 and
# resumes when rerun. The side venv (${LEROBOT6_VENV:-/tmp/lerobot6-venv}, ~7 GB: torch's CUDA wheel) is built
# once with $PYTHON312: lerobot with its training and diffusion extras, then this checkout of dexvil without its
# torch pin (lerobot 0.6.1 needs torch < 2.12) and dexvil's other requirements.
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
WANTED="lerobot[training,diffusion]==0.6.1 ${DEXVIL_REQUIREMENTS[*]} dexvil@$ROOT"

build() {  # pip's output goes to $VENV/pip.log (it reports dexvil's torch pin as unmet)
    pip() { "$VENV/bin/pip" install "$@" >> "$VENV/pip.log" 2>&1 || { tail -20 "$VENV/pip.log"; exit 1; }; }
    pip "lerobot[training,diffusion]==0.6.1"
    pip "${DEXVIL_REQUIREMENTS[@]}"
    pip --no-deps -e "$ROOT"
}
# shellcheck source=side_venv.sh
source "$ROOT/scripts/side_venv.sh"
side_venv lerobot-diffusion "$VENV" "$WANTED" build "$PYTHON312"

export MUJOCO_GL="${MUJOCO_GL:-egl}"
DEMOS="$FEW/few-demo/$TASK/demos/seed0.hdf5"
if [ ! -f "$DEMOS" ]; then  # as `dexvil reproduce few-demo` collects seed 0's (seeds 0-9, 84², the task's expert)
    "$ROOT/.venv/bin/dexvil" collect --task "$TASK" --episodes 10 --size 84 --seed 0 --workers auto --out "$DEMOS"
fi
"$VENV/bin/python" "$ROOT/scripts/lerobot_diffusion.py" --task "$TASK" --demos "$DEMOS" \
    --out "$FEW/lerobot-diffusion/$TASK/seed0" "$@"
