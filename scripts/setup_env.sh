#!/usr/bin/env bash
# Shared setup for scripts/run.sh and scripts/test.sh. Source it, do not execute it:
#   source scripts/setup_env.sh
# Creates or updates <repo>/.venv, installs the package editable with .[pypi,fast,sweep,test] from
# PyPI at the versions of constraints.txt, and exports the environment every ROS process here
# needs. Idempotent: pip runs only when setup.py / setup.cfg / package.xml / constraints.txt /
# the Python version / the repo path changed (hash kept in .venv).
# Variables: TVSMC_PYTHON (interpreter to build the venv from, default python3),
#            TVSMC_VENV (venv folder, default <repo>/.venv), TVSMC_EXTRAS (default pypi,fast,sweep,test).

tvsmc_die() {
    echo "setup_env: $*" >&2
    return 1
}

tvsmc_python_ok() {
    # A Python >= 3.10 that can make a venv with pip in it.
    "$1" -c 'import sys; raise SystemExit(sys.version_info < (3, 10))' 2>/dev/null \
        && "$1" -c 'import venv, ensurepip' 2>/dev/null
}

tvsmc_install_venv_support() {
    local py="$1" ver
    ver="$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
        echo "setup_env: $py cannot create venvs; installing python${ver}-venv with apt-get" >&2
        DEBIAN_FRONTEND=noninteractive apt-get update -qq \
            && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "python${ver}-venv" python3-venv \
            || tvsmc_die "apt-get install python${ver}-venv failed"
    else
        tvsmc_die "$py cannot create virtual environments (venv/ensurepip missing).
  Install it first, e.g. on Debian/Ubuntu:  sudo apt-get install python${ver}-venv
  or point TVSMC_PYTHON at another Python >= 3.10."
    fi
}

tvsmc_link_share() {
    # An editable pip install skips data_files, so register the package in the venv's ament
    # index by hand, the way `colcon build --symlink-install` does: get_package_share_directory
    # ('tvsmc_ros') then finds the repo's live package.xml, config/ and launch/.
    local repo="$1" venv="$2" share="$2/share/tvsmc_ros" item
    mkdir -p "$venv/share/ament_index/resource_index/packages" "$share" || return 1
    : > "$venv/share/ament_index/resource_index/packages/tvsmc_ros" || return 1
    for item in package.xml config launch; do
        ln -sfn "$repo/$item" "$share/$item" || return 1
    done
}

tvsmc_setup_env() {
    local here repo py venv extras stamp want have
    here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
    repo="$(cd "$here/.." && pwd)"
    py="${TVSMC_PYTHON:-python3}"
    venv="${TVSMC_VENV:-$repo/.venv}"
    extras="${TVSMC_EXTRAS:-pypi,fast,sweep,test}"

    command -v "$py" >/dev/null 2>&1 \
        || tvsmc_die "no '$py' on PATH: install Python 3.11 (Debian 12: apt-get install python3)" \
        || return 1
    "$py" -c 'import sys; raise SystemExit(sys.version_info < (3, 10))' \
        || tvsmc_die "$("$py" --version 2>&1) is too old: need Python >= 3.10" || return 1
    # A venv left half-made (e.g. by a `python -m venv` without ensurepip) has no pip: redo it.
    if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
        tvsmc_python_ok "$py" || tvsmc_install_venv_support "$py" || return 1
        tvsmc_python_ok "$py" || tvsmc_die "$py still cannot create venvs" || return 1
        echo "setup_env: creating $venv" >&2
        rm -rf "$venv"
        "$py" -m venv "$venv" || tvsmc_die "python -m venv $venv failed" || return 1
    fi

    stamp="$venv/.tvsmc_setup.sha256"
    want="$(cd "$repo" && { cat setup.py setup.cfg package.xml constraints.txt; "$venv/bin/python" -VV
        echo "extras=$extras repo=$repo"; } | sha256sum | cut -d' ' -f1)"
    have="$(cat "$stamp" 2>/dev/null || true)"
    if [ "$want" != "$have" ]; then
        echo "setup_env: installing tvsmc_ros[$extras] into $venv (this takes a few minutes" \
            "the first time)" >&2
        rm -f "$stamp"
        # colcon's setup.py build needs setuptools < 80 (newer ones drop `setup.py develop`).
        # constraints.txt: the versions the suite last passed with, so that a new release of a
        # dependency (numpy's type stubs, say) cannot change a CI run; setup.py keeps ranges.
        "$venv/bin/python" -m pip install --quiet "setuptools<80" \
            && "$venv/bin/python" -m pip install --quiet -c "$repo/constraints.txt" \
                -e "$repo[$extras]" \
            || tvsmc_die "pip install of $repo[$extras] failed (see the pip output above)" \
            || return 1
        echo "$want" > "$stamp"
    fi
    tvsmc_link_share "$repo" "$venv" || return 1

    export VIRTUAL_ENV="$venv"
    export PATH="$venv/bin:$PATH"
    # The ROS wheels install their ament index under the venv prefix.
    case ":${AMENT_PREFIX_PATH:-}:" in
        *":$venv:"*) ;;
        *) export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
    esac
    # DDS stays on this machine unless the user explicitly says otherwise.
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    export RCUTILS_LOGGING_BUFFERED_STREAM="${RCUTILS_LOGGING_BUFFERED_STREAM:-0}"
    export TVSMC_REPO="$repo"
}

tvsmc_setup_env
