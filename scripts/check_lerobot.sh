#!/usr/bin/env bash
# Proof that LeRobot's own LeRobotDataset (lerobot 0.4.4) opens what `dexvil dataset export --format lerobot`
# writes: collects 2 door episodes at 64×64 from two cameras, exports them, and compares every row and frame
# that LeRobot returns with the HDF5 file (scripts/check_lerobot.py). Not part of `make test`.
#
# The side venv (${LEROBOT_VENV:-/tmp/lerobot-venv}, ~5.5 GB: torch's CUDA wheel) is built once, outside
# the repo. lerobot 0.4.4 pins torch<2.11, torchvision<0.26 and torchcodec<0.11; here torch 2.14.1 and
# torchvision 0.29.1 are installed, so lerobot goes in with --no-deps, then the requirements its dataset
# code imports (bounds from its metadata), with torchcodec 0.17 (the release for torch ≥ 2.11). torchcodec
# decodes with the system's FFmpeg libraries: they are installed with apt-get when missing.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${LEROBOT_VENV:-/tmp/lerobot-venv}"
PYTHON311="${PYTHON311:-/root/.pyenv/versions/3.11.7/bin/python}"
REQUIREMENTS=(
    "datasets>=4.0.0,<5.0.0" "huggingface-hub>=0.34.2,<0.36.0" "av>=15.0.0,<16.0.0" "packaging>=24.2,<26.0"
    "accelerate>=1.10.0,<2.0.0" "torchcodec==0.17.0" "h5py>=3.10"
)
WANTED="torch==2.14.1 torchvision==0.29.1 lerobot==0.4.4 ${REQUIREMENTS[*]}"

build() {  # pip's output goes to $VENV/pip.log (it reports lerobot's pins as unmet)
    pip() { "$VENV/bin/pip" install "$@" >> "$VENV/pip.log" 2>&1 || { tail -20 "$VENV/pip.log"; exit 1; }; }
    pip torch==2.14.1 torchvision==0.29.1
    pip --no-deps lerobot==0.4.4
    pip "${REQUIREMENTS[@]}"
}
# shellcheck source=side_venv.sh
source "$ROOT/scripts/side_venv.sh"
side_venv check-lerobot "$VENV" "$WANTED" build
if ! "$VENV/bin/python" -c "import sys, torchcodec; sys.exit(torchcodec.ffmpeg_major_version is None)"; then
    echo "== installing FFmpeg's shared libraries for torchcodec"
    apt-get update -q > /dev/null
    apt-get install -y -q --no-install-recommends libavcodec-dev libavformat-dev libavdevice-dev \
        libavfilter-dev libswscale-dev libswresample-dev libavutil-dev > /dev/null
fi

WORK="$(mktemp -d "${TMPDIR:-/tmp}/dexvil-check-lerobot.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT
# The experts come from their public URLs, or from a local mirror named by DEXVIL_EXPERTS_URL (as for dexvil).
export MUJOCO_GL="${MUJOCO_GL:-egl}"
# LeRobot reads a local root without the Hub; offline makes sure nothing tries. datasets' cache stays in WORK.
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 HF_HOME="$WORK/hf"

echo "== collecting 2 door episodes at 64×64 (vil_camera, fixed)"
"$ROOT/.venv/bin/dexvil" collect --task door --episodes 2 --size 64 --camera vil_camera --camera fixed \
    --out "$WORK/door.hdf5" --workers 2 2> /dev/null
echo "== exporting"
"$ROOT/.venv/bin/dexvil" dataset export "$WORK/door.hdf5" --format lerobot --out "$WORK/lerobot" 2> /dev/null
echo "== opening it with LeRobotDataset (lerobot $("$VENV/bin/python" -c \
    'import importlib.metadata as m; print(m.version("lerobot"))'))"
"$VENV/bin/python" "$ROOT/scripts/check_lerobot.py" "$WORK/door.hdf5" "$WORK/lerobot"
