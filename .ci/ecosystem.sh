#!/usr/bin/env bash
# Ecosystem examples, each in its own venv (versions conflict: RLlib pins gymnasium 1.2.2):
# SB3 + SuperSuit, TorchRL, RLlib, BenchMARL. The pinned CPU torch goes first and again on the
# library's own line, so pip never swaps it. REQUIRE_ECOSYSTEM=1 turns a missing library
# into a failure, and any skip fails the step.
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg PIP_DISABLE_PIP_VERSION_CHECK=1 REQUIRE_ECOSYSTEM=1 RAY_USAGE_STATS_ENABLED=0
TORCH="torch==2.13.0"

# step NAME "PIP PACKAGES" TEST_FILES...
step() {
    local name=$1 packages=$2 venv=".venv-$1"
    shift 2
    printf '\n== ecosystem: %s (%ds)\n' "$name" "$SECONDS"
    local t0=$SECONDS
    rm -rf "$venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet "$TORCH"
    # shellcheck disable=SC2086 # the package list splits on purpose
    "$venv/bin/pip" install --quiet -e ".[dev]" $packages "$TORCH"
    printf 'install: %ds\n' $((SECONDS - t0))
    "$venv/bin/pip" list 2>/dev/null |
        grep -iE '^(torch|gymnasium|pettingzoo|numpy|stable.baselines3|supersuit|torchrl|tensordict|ray|benchmarl) ' || true
    t0=$SECONDS
    local log
    log=$(mktemp)
    "$venv/bin/python" -m pytest -q -p no:cacheprovider -rs "$@" 2>&1 | tee "$log" | tail -n 5
    if grep -qE '(^SKIPPED| skipped)' "$log"; then
        echo "ecosystem $name: a test was skipped" >&2
        exit 1
    fi
    printf 'tests: %ds\n' $((SECONDS - t0))
}

step sb3 "stable-baselines3==2.9.2 supersuit==3.11.0" \
    tests/ecosystem/test_sb3_dqn.py tests/ecosystem/test_supersuit_vec.py
step torchrl "torchrl==0.15.0 tensordict==0.15.7" tests/ecosystem/test_torchrl_pettingzoo.py
step rllib "ray[rllib]==2.61.0 gymnasium==1.2.2" \
    tests/ecosystem/test_rllib.py tests/ecosystem/test_ray_executor.py
# BenchMARL 1.5.2 takes torchrl < 0.12; 0.11.1 (with tensordict 0.11.0) runs on torch 2.13.
step benchmarl "benchmarl==1.5.2 torchrl==0.11.1 tensordict==0.11.0" tests/ecosystem/test_benchmarl.py

printf '\n== ecosystem: done (%ds)\n' "$SECONDS"
