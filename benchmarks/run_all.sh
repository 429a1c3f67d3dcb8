#!/usr/bin/env bash
# Every figure in docs/results.md and the README, measured again on the code as it is, one command
# after another (never beside another heavy job: the timings would say so), then the report.
# About 45 minutes on a 2-core machine, and 50 more for the team figures (SKIP_TEAM=1 leaves those
# as they are). The figures of training runs (the generalist's seeds and time, the ablation, the
# sweeps) need those runs and are not measured here. Run from the repository root with hgam-fly
# installed.
set -euo pipefail
cd "$(dirname "$0")/.."
F=docs/figures
POLICIES=hgam-s0,hgam-s1,hgam-s2,maddpg,maac,greedy,greedy-cover,planner,random

hgam-fly eval --profile paper-2m1c --policy "$POLICIES" --episodes 100 --seed 0 --json $F/table2-local.json \
    --plot $F/paths-paper-2m1c.png
hgam-fly eval --profile paper-2m1c-global --policy hgam,maddpg,maac,greedy,greedy-cover,planner --episodes 100 \
    --seed 0 --json $F/table3-global.json
hgam-fly eval --profile paper-2m1c-dynamic --policy policies/paper-2m1c-hgam,greedy,greedy-cover,planner --episodes 100 --seed 0 \
    --json $F/eval-paper-2m1c-dynamic.json --plot $F/paths-paper-2m1c-dynamic.png
python benchmarks/table2_fresh.py --json $F/table2-fresh.json
python benchmarks/shield_variants.py --json $F/shield-variants.json
python benchmarks/generalist_eval.py --episodes 100 --seed 400 --json $F/generalist-eval.json
python benchmarks/generalist_eval.py --episodes 100 --seed 500 --json $F/generalist-eval-500.json \
    --case-dir $F/generalist-500
python benchmarks/generalist_shield.py --json $F/generalist-shield.json
for world in dynamic blackout; do
    for policy in hgam planner-mission; do
        hgam-fly sim --profile paper-2m1c-$world --policy $policy --seed 100 --episodes 10 --tlog-dir runs/sim \
            --json $F/sim-$world-$policy.json
    done
done
hgam-fly sim --policy planner-mission --seed 100 --episodes 20 --tlog-dir runs/sim --json $F/sim-planner-mission.json
hgam-fly sim --uavs 2m1c --json $F/sim-2m1c.json
cp "$(python -c "import json; print(json.load(open('$F/sim-2m1c.json'))['episodes'][0]['run_dir'])")/trajectory.png" \
    $F/sim-trajectory.png
python benchmarks/first_run.py --json $F/first-run.json
hgam-fly bench gap --policy hgam --episodes 20 --json $F/gap-hgam.json
hgam-fly bench agent --policy greedy,hgam --json $F/bench-agent.json
hgam-fly bench sim --json $F/bench-sim.json
hgam-fly bench env --num-envs 1024 --steps 200 --json $F/bench-env.json
hgam-fly bench learner --algo all --json $F/bench-learner.json
hgam-fly bench relay --policy hgam --seeds 6 --json $F/relay-hgam.json
hgam-fly bench safety --episodes 200 --json $F/bench-safety.json
if [ -z "${SKIP_TEAM:-}" ]; then
    hgam-fly bench team --episodes 60 --json $F/team-lockstep.json
    hgam-fly bench team --episodes 60 --loss 0.3 --latency 0.3 --no-sim --json $F/team-degraded.json
    hgam-fly bench team --episodes 1 --kill 1@200 --no-sim --json $F/team-kill.json
    python benchmarks/team_realtime.py --json $F/team-realtime.json
fi
python benchmarks/report.py
