"""Generate ``docs/results.md`` (every table) and the README's results block (the headline ones)
from the JSON files the commands write, so that a figure and its table cannot drift apart.

    python benchmarks/report.py            # rewrite both from docs/figures/*.json
    python benchmarks/report.py --check    # exit 1 if either is out of date

Each claim names its file; each file carries the command that wrote it and the code it ran on
(``"run"``: :mod:`hgam_fly.provenance`). A missing file is reported as missing, never invented.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
RESULTS = ROOT / "docs" / "results.md"
README = ROOT / "README.md"
START, END = "<!-- results:start (benchmarks/report.py) -->", "<!-- results:end -->"
METRICS = (("C", "C"), ("omega", "ω"), ("upsilon", "υ"), ("D", "D"), ("F", "F"))
PAPER_LOCAL = {"C": 0.928, "omega": 0.929, "upsilon": 0.298, "D": 0.613, "F": 0.969}
PAPER_GLOBAL = {"C": 0.582, "omega": 0.610, "upsilon": 0.422, "D": 0.370, "F": 0.989}


def load(name: str) -> dict | None:
    path = FIGURES / name
    return json.loads(path.read_text()) if path.is_file() else None


def num(x, digits: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def stat(s: dict) -> str:
    return num(s["mean"]) if s.get("ci95") is None else f"{num(s['mean'])} ± {num(s['ci95'])}"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def source(d: dict, name: str) -> str:
    run = d.get("run") or {}
    code = run.get("code_date") or "unknown date"
    commit = (run.get("commit") or "")[:10]
    where = f"code of {code}" + (f" ({commit}{', uncommitted changes' if run.get('dirty') else ''})" if commit else "")
    cmd = run.get("command") or "(command not recorded)"
    machine = (run.get("machine") or {}).get("cpu")
    return f"`{cmd}` → `docs/figures/{name}`; {where}" + (f"; {machine}, {run['machine']['cores']} cores"
                                                             if machine else "")


# --- the claims ---------------------------------------------------------------------------------

def worst_cell(episodes: list[dict]) -> str:
    """The three worst episodes as "C (ending, seed)", lowest C first (``by``: whose episode)."""
    return "; ".join(f"{num(w['C'], 2)} ({w['cause']}, {w['by'] + ' ' if 'by' in w else ''}seed {w['seed']})"
                     for w in sorted(episodes, key=lambda w: w["C"])[:3]) or "n/a"


def eval_table(d: dict, names: list[str] | None = None, paper: dict | None = None, seeds3: list[str] | None = None):
    res = d["results"]
    names = [n for n in (names or list(res)) if n in res]
    header = ["metric ↑"] + (["HGAM, 3 seeds (sd)"] if seeds3 else []) + names + (["paper HGAM"] if paper else [])
    rows = []
    for key, label in METRICS:
        row = [label]
        if seeds3:
            vals = [res[s][key]["mean"] for s in seeds3]
            row.append(f"{num(statistics.mean(vals))} ({num(statistics.stdev(vals))})")
        row += [stat(res[n][key]) for n in names]
        rows.append(row + ([num(paper[key])] if paper else []))
    rows.append(["ended by collision / depletion"] + (["" ] if seeds3 else [])
                + [f"{res[n]['collisions']:.0f} / {res[n]['depletions']:.0f}" for n in names] + ([""] if paper else []))
    if any("worst" in res[n] for n in [*names, *(seeds3 or [])]):
        pooled = [{**w, "by": s[5:]} for s in seeds3 or [] for w in res[s].get("worst", [])]
        rows.append(["worst 3: C (ending, seed)"] + ([worst_cell(pooled)] if seeds3 else [])
                    + [worst_cell(res[n].get("worst", [])) for n in names] + ([""] if paper else []))
    return table(header, rows)


def claim_table2(d):
    seeds = [s for s in ("hgam-s0", "hgam-s1", "hgam-s2") if s in d["results"]]
    names = ["maddpg", "maac", "greedy", "greedy-cover", "planner", "random"]
    return eval_table(d, names, PAPER_LOCAL, seeds if len(seeds) == 3 else None), (
        f"{d['profile']}, local view, evaluation seeds {d['seed']}..{d['seed'] + d['episodes'] - 1}, mean ± 95% "
        "interval over episodes; HGAM as the mean and spread of three training seeds.")


def claim_table3(d):
    return eval_table(d, ["hgam", "maddpg", "maac", "greedy", "greedy-cover", "planner"], PAPER_GLOBAL), (
        f"{d['profile']}, global view, evaluation seeds {d['seed']}..{d['seed'] + d['episodes'] - 1}.")


def claim_dynamic(d):
    return eval_table(d), (f"{d['profile']} (the world changes mid-mission), evaluation seeds "
                           f"{d['seed']}..{d['seed'] + d['episodes'] - 1}.")


def claim_gap(d):
    t = d["tables"]
    def gap(k: str) -> str:
        e, s = t["eval"][k]["mean"], t["sim"][k]["mean"]
        return f"{100 * (s / e - 1):+.1f}%" if e else "n/a"

    rows = [[label, stat(t["eval"][k]), stat(t["sim"][k]), gap(k)] for k, label in METRICS]
    return table(["metric", "eval (batched)", "sim (MAVLink loop)", "gap"], rows), (
        f"policy {d['policy']}, {d['profile']}, seeds {d['seed']}..{d['seed'] + d['episodes'] - 1}, paired by seed; "
        "target: within 5% on C and D.")


def claim_agent(d):
    results = d.get("results", [d])
    rows = [[r["policy"], r["mode"], num(r["p50_ms"], 2), num(r["p99_ms"], 2), num(r["max_ms"], 2)] for r in results]
    return table(["policy", "run", "p50 ms", "p99 ms", "max ms"], rows), (
        "one decision: perception, policy and the CasADi safety QP; target p99 ≤ 1 ms.")


def runs(r):
    """ ", the median of N runs (lo-hi x)" where the figure is the median of several runs."""
    got, hosts = r.get("runs", []), r.get("runs_host_ms", [])
    host = f"; host loop {min(hosts):.0f}-{max(hosts):.0f} ms, {r['host_ms']:.0f} before this one" if hosts else ""
    return f", the median of {len(got)} runs ({min(got):.0f}-{max(got):.0f}x{host})" if len(got) > 1 else ""


def claim_sim(d):
    f, lk, rt, fz, st = d["fleet"], d["lockstep"], d["realtime"], d["fuzz"], d["step_response"]
    rows = [["velocity step 0 → 5 m/s", f"90% at {st['rise_time_s']:.2f} s, overshoot {100 * st['overshoot']:.1f}%"],
            [f"fleet of {f['n_vehicles']}, {f['physics_hz']} Hz physics", f"{f['real_time_factor']:.1f}x real time"],
            [f"lockstep {lk['team']}, scripted 50 Hz setpoints (target 100x)",
             f"{lk['realtime_factor']:.1f}x real time{runs(lk)}"]]
    for r in (d.get("realtime_reference"), rt):
        if r is not None:
            rows.append([f"real time, {r['n_vehicles']} vehicles, every stream (target p99 5 ms at 254)",
                         f"lateness p50 {r['lateness_p50_ms']:.2f} ms, p99 {r['lateness_p99_ms']:.2f} ms"])
    if "mission" in d:
        m = d["mission"]
        rows.append([f"`hgam-fly sim --uavs {m['team']}`, agents, lockstep (target 50x)",
                     f"{m['realtime_factor']:.1f}x real time over the flight{runs(m)}; start-up and shutdown "
                     f"{m['startup_s']:.1f} s apart"])
    mission = fz.get("mission")
    rows.append([f"{fz['sent']:,} random and mutated frames",
                 f"{'no crash' if not fz['crashed'] else 'CRASHED'}, {fz['dropped']:,} dropped and counted, "
                 f"{fz['pings_answered']}/{fz['pings_sent']} pings answered"
                 + (f"; the mission protocol refused {mission['uploads_refused']:,} uploads and ignored "
                    f"{mission['items_ignored']:,} items, and a valid upload right after "
                    f"{'was held' if fz.get('mission_upload_ok') else 'FAILED'}" if mission else "")])
    caption = "the PX4-like vehicles behind their MAVLink endpoints."
    host = d.get("host")
    if host is not None:
        caption += (f" The host's speed meanwhile: a fixed {host['reference_iterations']:,}-iteration Python loop "
                    f"took {host['reference_ms_before']:.0f} ms before and {host['reference_ms_after']:.0f} ms "
                    "after (on this shared host it moves by up to 2x within minutes, and the figures with it).")
    return table(["figure", "measured"], rows), caption


def claim_env(d):
    rows = [[f"{d['num_envs']} worlds", f"{d['env_steps_per_s']:,.0f}",
             f"{d['vmas_env_steps_per_s']:,.0f}" if d.get("vmas_env_steps_per_s") else "not run",
             num(d.get("ratio_vs_vmas"), 2), f"{d['env_memory_mib']:.1f} MiB"]]
    return table(["batch", "ours, env-steps/s", "VMAS navigation, env-steps/s", "ratio", "env memory"], rows), (
        "the batched env of paper-2m1c (full observations, rewards, auto-reset) beside VMAS in the same command.")


def claim_learner(d):
    rows = [[a, r.get("layout", "slots"), str(r["batch"]), f"{r['updates_per_s']:.1f}", f"{r['ms_per_update']:.1f}",
             num(r.get("gflop_per_update"), 2), num(r.get("vs_reference"), 3),
             num(r.get("vs_reference_at_reference_rate"), 3)]
            for a, r in d.items() if isinstance(r, dict) and "updates_per_s" in r]
    return table(["learner", "layout", "batch", "updates/s", "ms per update", "GFLOP per update", "of the reference",
                  "of the reference at its arithmetic rate"], rows), (
        "one update: one critic and one actor gradient step for every role on a batch (paper-2m1c, 2m1c), one "
        "torch thread; beside each, the fixed torch workload of `shared/bench/torch_ref.py` (a 148-256-256-2 MLP, "
        "batch 256, one thread) timed before and after it in the same process, which normalises the machine. "
        "GFLOP as torch's FlopCounterMode counts them; the last column is the ratio an update would reach at the "
        "reference's own GFLOP/s, the ceiling for these network widths. Target: HGAM at batch 256 >= 0.37 of "
        "the reference.")


def claim_relay(d):
    m = d["mean"]
    rows = [["nominal (50 ms, no loss)", num(m["nominal"]["C"]), num(m["nominal"]["D"])],
            [f"{100 * d['loss']:.0f}% loss, {1000 * d['latency_s']:.0f} ms", num(m["degraded"]["C"]),
             num(m["degraded"]["D"])]]
    return table(["team relay", "C", "D"], rows), (
        f"policy {d['policy']}, seeds {d['seeds'][0]}..{d['seeds'][-1]}; relative drop of C "
        f"{100 * d['c_relative_drop']:.1f}% (target ≤ 10%).")


def claim_safety(d):
    rows = [[r["motion"], f"{r['off']['collision_episodes']}/{r['episodes']}",
             f"{r['on']['collision_episodes']}/{r['episodes']}", f"{100 * r['on']['intervention_rate']:.0f}%"]
            for r in d["results"]]
    return table(["motion", "collisions, layer off", "collisions, layer on", "interventions"], rows), (
        "random actions from every UAV, the same episodes with the safety layer off and on.")


def claim_first_run(d):
    trials = d.get("trials") or [d]      # one trial per fresh install
    rows = [[str(k + 1), f"{t['install_s']:.0f} s", f"{t['first_s']:.1f} s", f"{t['second_s']:.1f} s",
             f"{t['first_over_second']:.2f}",
             f"{100 * t['first_steal']:.0f}% / {100 * t['second_steal']:.0f}%" if "first_steal" in t else ""]
            for k, t in enumerate(trials)]
    worst = max(t["first_over_second"] for t in trials)
    return table(["install", "`pip install .`", "first `sim --uavs 2m1c` (compiles)", "second", "first / second",
                  "CPU stolen by the host"], rows), (
        f"`pip install .` in a fresh environment, then `hgam-fly sim --uavs 2m1c` twice, whole commands; "
        f"worst first / second {worst:.2f} (target ≤ {d['target_first_over_second']:.0f}).")


def claim_mission(d):
    rows = [[str(e["seed"]), f"{e['steps']}", e["cause"] or "", *[num(e["metrics"][k]) for k, _ in METRICS],
             f"{e['wall_s']:.1f} s"] for e in d["episodes"]]
    return table(["seed", "steps", "ended", *[lab for _, lab in METRICS], "wall"], rows), (
        f"the whole mission over MAVLink, policy {d['policy']}, lockstep, one agent process per UAV.")


def claim_generalist(d):
    rows = []
    for name, c in d["cases"].items():
        r = c["results"]
        h, gc, pl = r["hgam"], r["greedy-cover"], r["planner"]
        # the target's reference: the better of greedy-cover and planner in a dynamic world, else greedy-cover
        ref = max(gc["C"]["mean"], pl["C"]["mean"]) if c["kind"] == "dynamic" else gc["C"]["mean"]
        upper = num(r["planner-replan"]["C"]["mean"]) if "planner-replan" in r else ""
        label = name + (" (zero-shot)" if c["kind"] == "zero-shot" else "")
        rows.append([label, c.get("team") or "", stat(h["C"]), num(gc["C"]["mean"]), num(pl["C"]["mean"]), upper,
                     f"{h['C']['mean'] / ref:.3f}" if ref else "n/a", f"{num(h['F']['mean'])} / {num(gc['F']['mean'])}",
                     f"{h['collisions']:.0f}+{h['depletions']:.0f} / {gc['collisions']:.0f}+{gc['depletions']:.0f}"])
    return table(["case", "team", "C hgam", "greedy-cover", "planner", "planner-replan", "hgam / ref.",
                  "F hgam / g-c", "collided+dry hgam / g-c"], rows), (
        f"the shipped generalist with the shield its manifest names, evaluation seeds "
        f"{d['seed']}..{d['seed'] + d['episodes'] - 1}. planner-replan "
        "re-plans from the full state: the privileged upper bound. ref.: the better of greedy-cover and planner "
        "in dynamic worlds (target 1.05), else greedy-cover (target 1.00, F too).")


def claim_generalist_worst(d):
    rows = [[name, worst_cell(c["results"]["hgam"].get("worst", [])),
             worst_cell(c["results"]["greedy-cover"].get("worst", []))] for name, c in d["cases"].items()]
    return table(["case", "hgam: C (ending, seed)", "greedy-cover: C (ending, seed)"], rows), (
        f"the three worst episodes of the shipped generalist and of greedy-cover in each case, evaluation seeds "
        f"{d['seed']}..{d['seed'] + d['episodes'] - 1}.")


def claim_generalist_shield(d):
    variants = list(d["variants"])
    rows = []
    for name, c in d["cases"].items():
        cells = [f"{num(v['C'])} ({v['collisions']}+{v['depletions']})" for v in c["variants"].values()]
        base = c["baselines"]
        rows.append([name, *cells, num(base["greedy-cover"]["C"]),
                     num(base["planner"]["C"]) if "planner" in base else "",
                     " / ".join(num(v["F"]) for v in c["variants"].values()) + f" / {num(base['greedy-cover']['F'])}"])
    lo, hi = d["seed"], d["seed"] + d["episodes"] - 1
    return table(["case", *[f"C {v} (collided+dry)" for v in variants], "greedy-cover C", "planner C",
                  "F of each shield / greedy-cover"], rows), (
        f"the shipped generalist's actors with {len(variants)} action shields, validation seeds {lo}..{hi} "
        "(the choice of its manifest's stages; `hgam_fly/baselines/shield.py`), C with the missions ended by a "
        "collision + a MUAV run dry, beside greedy-cover and, in dynamic worlds, the planner.")


def claim_loop(d):
    """An ``hgam-fly sim`` of the HGAM agents, beside the planner mission flown on the same profile and
    seeds (``sim-<world>-planner-mission.json`` next to ``sim-<world>-hgam.json``)."""
    world = d["profile"].removeprefix("paper-2m1c-")
    other = load(f"sim-{world}-planner-mission.json")
    runs = {"hgam agents": d} | ({"planner mission": other} if other else {})
    header = ["flown by", *[lab for _, lab in METRICS], "collisions / depletions"]
    rows = []
    for name, r in runs.items():
        ends = [e["cause"] for e in r["episodes"]]
        rows.append([name, *[stat(r["summary"][k]) for k, _ in METRICS],
                     f"{ends.count('collision')} / {ends.count('depleted')}"])
    seeds = [e["seed"] for e in d["episodes"]]
    return table(header, rows), (
        f"{d['profile']} over MAVLink, lockstep, seeds {min(seeds)}..{max(seeds)}: the HGAM agents beside the "
        f"pre-planned route flown as autopilot missions (`--policy planner-mission`, "
        f"`sim-{world}-planner-mission.json`).")


def claim_generalist_seeds(d):
    names = [Path(f).name for f in d["folders"]]
    rows = [[name, c.get("team") or "", f"{num(c['C_mean'])} ({num(c['C_sd'])})",
             *[num(v["C"]) for v in c["seeds"].values()]] for name, c in d["cases"].items()]
    return table(["case", "team", "C, mean (sd) of the seeds", *names], rows), (
        f"the generalist's recipe trained with {len(names)} seeds, each seed's checkpoint chosen by `hgam-fly select` "
        f"on validation seeds, all evaluated on evaluation seeds {d['seed']}..{d['seed'] + d['episodes'] - 1}, "
        "each folder flown with the shield its manifest names.")


def claim_generalist_time(d):
    rows = [[f"{v['env_steps']:,}", f"{v['wall_s'] / 60:.1f} min", num(v["C"])] for v in d["validations"]]
    p = d.get("passed_greedy_cover_at")
    passed = (f"first above it at {p['env_steps']:,} env steps, {p['wall_s'] / 60:.1f} min" if p else
              "never above it")
    return table(["env steps", "wall", "validation C"], rows), (
        f"the generalist's training ({d['env_steps']:,} env steps in {d['wall_s'] / 60:.1f} min of wall, two "
        f"trainings side by side on the machine below); greedy-cover on the same {d['validation_episodes']} "
        f"validation missions of the {d['family']} family: C {num(d['greedy_cover_C'])}, {passed}.")


ABLATION_LABELS = {"hgam": "hgam: graph attention over the set", "maddpg": "maddpg: an MLP over the padded set",
                   "mean": "mean: a mean over the set", "none": "none: no neighbour input",
                   "pure-rl": "hgam, pure RL: no teacher, no shield", "greedy-cover": "greedy-cover (the teacher)"}


def claim_ablation(d):
    rows = []
    for name, r in d["results"].items():
        wall = d["train_wall_s"].get(name)
        rows.append([ABLATION_LABELS.get(name, name), stat(r["C"]), stat(r["F"]),
                     f"{r['collisions']:.0f} / {r['depletions']:.0f}", f"{wall / 60:.0f} min" if wall else "",
                     worst_cell(r.get("worst", []))])
    lo, hi = d["eval_seeds"]
    return table(["variant", "C", "F", "collisions / depletions", "training", "worst 3: C (ending, seed)"], rows), (
        f"the {d['family']} family, one training seed each, {d['budget']:,} env steps of the same recipe (DAgger "
        f"from greedy-cover, then CTDE fine-tuning; two trainings side by side), the last checkpoint of each; "
        f"evaluation seeds {lo}..{hi} of the family, mean ± 95% interval over episodes. Curves: "
        "`docs/figures/curves-family-ablation.png`.")


def claim_shield_variants(d):
    rows = []
    for r in d["rows"]:
        cells = []
        for block in r["blocks"].values():
            cells.append(" / ".join(num(x["C"]) for x in block))
        coll = sum(x["collisions"] for b in r["blocks"].values() for x in b)
        dry = sum(x["depletions"] for b in r["blocks"].values() for x in b)
        rows.append([r["variant"], *cells, str(coll), str(dry)])
    blocks = list(d["rows"][0]["blocks"])
    n = len(blocks) * len(d["policies"]) * d["episodes_per_block"]
    return table(["shield", *[f"C s0 / s1 / s2, seeds {b}" for b in blocks], "collisions", "dry endings"], rows), (
        f"{d['profile']}, the specialists {', '.join(d['policies'])} with the action shield's flight stages varied "
        f"(`hgam_fly/baselines/shield.py`), {d['episodes_per_block']} validation episodes per block and policy "
        f"({n} in all per row); collisions and dry endings summed over them.")


def claim_fresh_blocks(d):
    rows = []
    for block, res in d["blocks"].items():
        seeds = [s for s in ("hgam-s0", "hgam-s1", "hgam-s2") if s in res]
        vals = {k: statistics.mean(res[s][k]["mean"] for s in seeds) for k, _ in METRICS}
        fails = sum(res[s]["collisions"] + res[s]["depletions"] for s in seeds)
        shipped = res.get("hgam")
        pooled = [{**w, "by": s[5:]} for s in seeds for w in res[s].get("worst", [])]
        rows.append([block, *[num(vals[k]) for k, _ in METRICS], f"{fails:.0f} of {len(seeds) * d['episodes']}",
                     num(shipped["C"]["mean"]) if shipped else "",
                     f"{shipped['collisions'] + shipped['depletions']:.0f} of {d['episodes']}" if shipped else "",
                     worst_cell(pooled)])
    return table(["evaluation seeds", *[f"{label} (3 seeds)" for _, label in METRICS], "failed missions (3 seeds)",
                  "C shipped hgam", "failed, shipped hgam", "worst 3 of the seeds: C (ending, seed)"], rows), (
        f"{d['profile']}, local view, the three HGAM seeds and the shipped `hgam` as they ship (action shield with "
        "brake and battery hold) on disjoint blocks of evaluation seeds; a failed mission ends in a collision or "
        "with a MUAV run dry. Targets: C, ω ≥ 0.93, D ≥ 0.61, F ≥ 0.97, failed missions ≤ 3%.")


def claim_planner_mission(d):
    rows = [[str(e["seed"]), f"{e['steps']}", e["cause"] or "", *[num(e["metrics"][k]) for k, _ in METRICS]]
            for e in d["episodes"]]
    sm = d["summary"]
    rows.append(["mean", "", "", *[stat(sm[k]) for k, _ in METRICS]])
    return table(["seed", "steps", "ended", *[lab for _, lab in METRICS]], rows), (
        f"{d['profile']}: the pre-planned routes uploaded over the MAVLink mission protocol and flown in "
        "AUTO.MISSION, no agents (`--policy planner-mission`), lockstep; target C >= 0.95 on the static world.")


def claim_team(d):
    t, sm = d["tables"]["team"], d["tables"].get("sim")
    header = ["metric", "fly --team (team link)"] + (["sim (simulator's relay)", "paired difference, 95%",
                                                     "gap of the means"] if sm else [])
    rows = []
    for key, label in METRICS:
        row = [label, stat(t[key])]
        if sm:
            pr = d["paired"][key]
            row += [stat(sm[key]), f"{pr['mean_diff']:+.3f} ± {pr['ci95']:.3f}", f"{100 * pr['relative']:+.1f}%"]
        rows.append(row)
    ends = ", ".join(f"{side} {e['collision']} / {e['depleted']}" for side, e in d["endings"].items())
    link = (f"team link with {100 * d['loss']:.0f}% loss and {1000 * d['latency_s']:.0f} ms latency"
            if d["loss"] or d["latency_s"] else "nominal team link")
    return table(header, rows), (
        f"policy {d['policy']}, {d['profile']}, seeds {d['seed']}..{d['seed'] + d['episodes'] - 1}, lockstep, {link}; "
        f"collisions / depletions: {ends}; the members' worlds agreed in {d['worlds_agreed']} of {d['episodes']} "
        "missions.")


def claim_team_kill(d):
    rows = [[str(k["seed"]), ", ".join(f"agent {a} at step {s}" for a, s in k["killed"].items()),
             f"{k['steps_per_s_before']:.0f}", f"{k['steps_per_s_after']:.0f}", str(k["lost_in_worlds"]),
             d["team"][i]["cause"], num(d["team"][i]["C"])] for i, k in enumerate(d["kills"])]
    return table(["seed", "killed", "clock steps/s before", "after", "lost in the others' worlds", "ended", "C"],
                 rows), "one agent of a team on external autopilots killed mid-mission (SIGKILL), lockstep."


def claim_team_realtime(d):
    n_agents = len(d["decisions"])
    cpu50 = d.get("decision_cpu_p50_ms") or [None] * n_agents
    cpu99 = d.get("decision_cpu_p99_ms") or [None] * n_agents
    rows = [[f"agent {i}", str(d["decisions"][i]), num(d["decision_p50_ms"][i], 2), num(d["decision_p99_ms"][i], 2),
             num(cpu50[i], 2), num(cpu99[i], 2)] for i in range(n_agents)]
    return table(["agent", "decisions", "p50 ms", "p99 ms", "CPU p50 ms", "CPU p99 ms"], rows), (
        f"the vehicles alone in real time and `hgam-fly fly --team 2m1c` against them, episode seed "
        f"{d['episode_seed']}: {d['steps']} steps, {d['cause']}, C {num(d['metrics']['C'])}, D "
        f"{num(d['metrics']['D'])}; the members' worlds {'agreed' if d['agree'] else 'differed'}; "
        f"{d['wall_s']:.0f} s wall. Decision latency (perception, policy, safety QP) of each agent, in wall "
        "time and in the agent's own CPU time (wall less the waits for a core: the simulator and three agents "
        "share two cores, and every mission step wakes all four at once):")


def claim_seeds_ray(d):
    rows = [["by hand: three `hgam-fly train` side by side", f"{d['hand_wall_s']:.0f} s", "1.00"]]
    if d.get("hand_one_thread_wall_s"):
        rows.append(["by hand, `NUMBA_NUM_THREADS=1` each", f"{d['hand_one_thread_wall_s']:.0f} s",
                     f"{d['hand_one_thread_wall_s'] / d['hand_wall_s']:.2f}"])
    rows.append([f"`hgam-fly train --seeds {','.join(map(str, d['seeds']))} --ray local`", f"{d['ray_wall_s']:.0f} s",
                 f"{d['ray_over_hand']:.2f} (target ≤ {d['target_ray_over_hand']})"])
    same = all(d["same_metrics"].values())
    metrics = "; ".join(f"seed {s}: C {num(r['C'])}" for s, r in d["ray"].items())
    return table(["three seeds of the recipe", "wall", "against by hand"], rows), (
        f"{d['budget']:,} env steps each, on this machine; the final validation metrics "
        f"{'are the same' if same else 'differ'} seed by seed ({metrics}).")


def claim_rollouts(d):
    s = d["single_process"]
    rows = [["one process", str(d["num_envs_per_worker"]), f"{s['env_steps_per_s']:,.0f}", "1.00"]]
    for r in d["workers"]:
        name = f"{r['workers']} Ray worker{'s' if r['workers'] != 1 else ''}"
        rows.append([name, str(r["worlds"]), f"{r['env_steps_per_s']:,.0f}", f"{r['speedup']:.2f}"])
    return table(["collection", "worlds", "env steps/s", "speed-up"], rows), (
        f"the RL phase's collection (actors, shield, teacher labels, env step, N-step assembly), "
        f"{d['seconds']:.0f} s each, on {d['cores']} cores.")


def claim_sweep(d):
    sw = d["sweep"]
    names = list(sw["space"])
    rows = []
    for k, r in enumerate(d["leaderboard"], 1):
        note = "default" if r["default"] else ("stopped early" if r["stopped_early"] else "")
        rows.append([str(k), *[f"{r[f'set:{n}']:.3g}" if isinstance(r[f"set:{n}"], float) else str(r[f"set:{n}"])
                               for n in names], num(r["best_validation_C"]), str(r["validations"]),
                     f"{r['env_steps']:,}", note])
    return table(["rank", *names, "best validation C", "validations", "env steps", ""], rows), (
        f"{sw['trials']} trials of {sw['algo']} on {sw['profile']}, {sw['budget']:,} env steps each, "
        f"{sw['search']} search with ASHA, validation seeds 10000.. ({sw['validation_episodes']} episodes per "
        f"validation). {d['verdict'][0].upper()}{d['verdict'][1:]}")


def claim_sweep_recheck(d):
    rows = []
    for name, r in d["results"].items():
        who = "default" if "1922bee3" in name else "best trial"
        rows.append([who, stat(r["C"]), stat(r["F"]), f"{r['collisions']:.0f} / {r['depletions']:.0f}"])
    return table(["checkpoint-best.pt of", "C", "F", "collisions / depletions"], rows), (
        "the sweep's best trial and its default trial on a fresh block of 100 validation seeds (10100..10199), "
        "mean ± 95% interval over episodes.")


CLAIMS: list[tuple[str, str, Callable, bool]] = [
    # (title, file, renderer, headline in the README)
    ("The paper's Table 2: HGAM in local view", "table2-local.json", claim_table2, True),
    ("Table 2 on fresh blocks of seeds, and failed missions", "table2-fresh.json", claim_fresh_blocks, False),
    ("The shield's flight stages, chosen on validation seeds", "shield-variants.json", claim_shield_variants, False),
    ("The paper's Table 3: global view", "table3-global.json", claim_table3, False),
    ("A world that changes mid-mission: the specialist", "eval-paper-2m1c-dynamic.json", claim_dynamic, False),
    ("One HGAM for any team and a changing world", "generalist-eval.json", claim_generalist, True),
    ("The generalist's worst episodes", "generalist-eval.json", claim_generalist_worst, False),
    ("The generalist on a second block of evaluation seeds", "generalist-eval-500.json", claim_generalist, False),
    ("The generalist's worst episodes on the second block", "generalist-eval-500.json", claim_generalist_worst,
     False),
    ("The generalist's shield, chosen on validation seeds", "generalist-shield.json", claim_generalist_shield,
     False),
    ("The generalist over three training seeds", "generalist-seeds.json", claim_generalist_seeds, False),
    ("The generalist's training time", "generalist-time.json", claim_generalist_time, False),
    ("Does attention help? An ablation on the family", "ablation-family.json", claim_ablation, False),
    ("The pre-planned route flown as autopilot missions", "sim-planner-mission.json", claim_planner_mission, False),
    ("A changing world in the loop: HGAM agents and the planner mission", "sim-dynamic-hgam.json",
     claim_loop, True),
    ("The team link down in the loop: HGAM agents and the planner mission", "sim-blackout-hgam.json",
     claim_loop, False),
    ("The front door: a whole mission over MAVLink", "sim-2m1c.json", claim_mission, False),
    ("The first run after an install", "first-run.json", claim_first_run, True),
    ("The loop flies as the batched world does", "gap-hgam.json", claim_gap, False),
    ("Agent decision latency", "bench-agent.json", claim_agent, False),
    ("The simulator", "bench-sim.json", claim_sim, False),
    ("The batched env against VMAS", "bench-env.json", claim_env, False),
    ("Learner speed", "bench-learner.json", claim_learner, False),
    ("A degraded team relay", "relay-hgam.json", claim_relay, False),
    ("A team on external autopilots, over the team link", "team-lockstep.json", claim_team, False),
    ("The team link degraded", "team-degraded.json", claim_team, False),
    ("A team member killed mid-mission", "team-kill.json", claim_team_kill, False),
    ("A team in real time", "team-realtime.json", claim_team_realtime, False),
    ("The safety layer", "bench-safety.json", claim_safety, False),
    ("Three seeds as one command on Ray", "seeds-ray.json", claim_seeds_ray, False),
    ("Rollout workers", "bench-rollouts.json", claim_rollouts, False),
    ("A sweep over two recipe settings", "sweep-recipe.json", claim_sweep, False),
    ("The sweep's best on fresh validation seeds", "sweep-recipe-recheck.json", claim_sweep_recheck, False),
]


def section(title: str, name: str, render: Callable, level: str) -> str:
    d = load(name)
    if d is None:
        return f"{level} {title}\n\nNot measured: `docs/figures/{name}` is missing.\n"
    body, note = render(d)
    return f"{level} {title}\n\n{note}\n\n{body}\n\n{source(d, name)}\n"


def results_md() -> str:
    parts = ["# Results\n", "Generated by `python benchmarks/report.py` from the JSON files in `docs/figures/`; each "
             "table ends with the command that wrote its file and the code it ran on. Timings depend on the "
             "machine and its load: compare figures measured side by side only.\n"]
    parts += [section(t, n, r, "##") for t, n, r, _ in CLAIMS]
    return "\n".join(parts)


def readme_block() -> str:
    parts = [START, "", "Headline figures (all of them, with their seeds and commands: `docs/results.md`).", ""]
    parts += [section(t, n, r, "###") for t, n, r, head in CLAIMS if head]
    return "\n".join([*parts, END])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="only check that both files are up to date")
    args = ap.parse_args()
    new_results = results_md()
    readme = README.read_text()
    if START not in readme or END not in readme:
        print(f"{README}: no results block ({START} ... {END}); add one where the results belong.", file=sys.stderr)
        return 2
    head, rest = readme.split(START, 1)
    new_readme = head + readme_block() + rest.split(END, 1)[1]
    stale = [p for p, text in ((RESULTS, new_results), (README, new_readme))
             if not p.is_file() or p.read_text() != text]
    if args.check:
        for p in stale:
            print(f"{p.relative_to(ROOT)} is out of date: run python benchmarks/report.py", file=sys.stderr)
        return 1 if stale else 0
    RESULTS.write_text(new_results)
    README.write_text(new_readme)
    print(f"wrote {RESULTS.relative_to(ROOT)} and the results block of {README.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
