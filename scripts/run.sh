#!/usr/bin/env bash
# One command from a fresh machine to a full run: bash scripts/run.sh [tvsmc run options]
# Sets up .venv (see scripts/setup_env.sh), then runs `tvsmc run "$@"` with DDS on localhost.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup_env.sh"

claim_domain_id() {
    # A free id in 1..101 (ids whose ports never collide with Linux ephemeral ports), held by
    # an flock on fd 9 for as long as this process (and the exec'd tvsmc) lives. Same lock
    # folder as test/conftest.py, so runs and test sessions on this machine never share one.
    local dir="${TMPDIR:-/tmp}/tvsmc_ros_domain_locks" start i id
    mkdir -p "$dir"
    start=$(( $$ % 101 ))
    for (( i = 0; i < 101; i++ )); do
        id=$(( 1 + (start + i) % 101 ))
        exec 9>"$dir/$id.lock"
        if flock -n 9; then
            echo "$id"
            return 0
        fi
        exec 9>&-
    done
    echo "run.sh: no free ROS_DOMAIN_ID in 1..101 on this machine" >&2
    return 1
}

if [ -z "${ROS_DOMAIN_ID:-}" ]; then
    # Not in a subshell: the lock fd must stay open in this process.
    claim_domain_id > "${TMPDIR:-/tmp}/tvsmc_run_domain.$$"
    ROS_DOMAIN_ID="$(cat "${TMPDIR:-/tmp}/tvsmc_run_domain.$$")"
    rm -f "${TMPDIR:-/tmp}/tvsmc_run_domain.$$"
    export ROS_DOMAIN_ID
fi
echo "run.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID" \
    "ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE" >&2
exec tvsmc run "$@"
