# Sourced by the scripts that check dexvil against another project from a side venv (check_robomimic.sh,
# check_lerobot.sh). Defines one function:
#
#   side_venv NAME VENV WANTED BUILD [PYTHON]
#
# It stops with exit 2 unless dexvil's own venv exists ($ROOT/.venv, from `make install`), then (re)builds
# VENV with PYTHON (default $PYTHON311) by calling the function named BUILD, unless VENV's stamp file says it was built for
# exactly WANTED (the pinned requirements, as one string). A build that fails leaves no stamp, so the next
# run builds again.
side_venv() {
    local name="$1" venv="$2" wanted="$3" build="$4" python="${5:-$PYTHON311}"
    local stamp="$venv/.dexvil-$name"
    if [ ! -x "$ROOT/.venv/bin/dexvil" ]; then
        echo "$name: no dexvil venv at $ROOT/.venv: run 'make install' first." >&2
        exit 2
    fi
    if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$wanted" ]; then
        echo "== building the side venv for $name in $venv"
        rm -rf "$venv"
        "$python" -m venv "$venv"
        "$build"
        echo "$wanted" > "$stamp"
    fi
}
