"""Every ArticuRiddle door of the ``door_slides`` edit (nine slide sideways, one pulls
out), ours' three students against those trained with ``train_slider`` (named once,
about 10% of the pool: ``ours@sliders``; named three times, about 24%:
``ours@sliders24``; those fine-tuned with PPO and the information reward on the same pool:
``ours@sliders24-ppo``; those trained on the 24% pool with eight steps of the hand's
motion in their proprioception, ``--stall-memory 8``: ``ours@stall8``; with the part's
motion and the fingers' instead, ``--stall-source part``: ``ours@stallpart``; each
fine-tuned with PPO for 200 and 600 iterations: ``ours@stall8-ppo``,
``ours@stallpart-ppo``, ``ours@stall8-ppo600``, ``ours@stallpart-ppo600``; the ``part``
students distilled from the teacher with ``--teacher-turn-after 0.2``:
``ours@stallpart-turn``; those fine-tuned with PPO: ``ours@stallpart-turn-ppo``), and
PartManip's students trained without and with the 24% pool
(``partmanip``, ``partmanip@sliders24``); writes
``focus.md`` beside this file. Run from the repository root:
``MUJOCO_GL=egl python results/manipulation_cpu/sliders/focus.py [OUT]``
(episodes go to OUT, default ``runs/slider_focus``; finished ones are reused)."""

import sys
from pathlib import Path

from hiddenkin.assets import load_split
from hiddenkin.eval.harness import read_jsonl
from hiddenkin.eval.manipulation import run_learned

HERE = Path(__file__).parent
R = HERE.parent
ROWS = {
    "ours": ["shipped", R / "ours_s1.pt", R / "ours_s2.pt"],
    "ours@sliders": [HERE / f"ours-sliders_s{s}.pt" for s in range(3)],
    "ours@sliders24": [HERE / f"ours-sliders24_s{s}.pt" for s in range(3)],
    "ours@sliders24-ppo": [HERE / f"ours-sliders24-ppo_s{s}.pt" for s in range(3)],
    "ours@stall8": [R / "stall" / f"ours-stall8_s{s}.pt" for s in range(3)],
    "ours@stallpart": [R / "stall" / f"ours-stallpart_s{s}.pt" for s in range(3)],
    "ours@stall8-ppo": [R / "stall" / f"ours-stall8-ppo_s{s}.pt" for s in range(3)],
    "ours@stallpart-ppo": [R / "stall" / f"ours-stallpart-ppo_s{s}.pt" for s in range(3)],
    "ours@stall8-ppo600": [R / "stall" / f"ours-stall8-ppo600_s{s}.pt" for s in range(3)],
    "ours@stallpart-ppo600": [R / "stall" / f"ours-stallpart-ppo600_s{s}.pt" for s in range(3)],
    "ours@stallpart-turn": [R / "stall" / f"ours-stallpart-turn_s{s}.pt" for s in range(3)],
    "ours@stallpart-turn-ppo": [
        R / "stall" / f"ours-stallpart-turn-ppo_s{s}.pt" for s in range(3)
    ],
    "partmanip": [R / f"partmanip_s{s}.pt" for s in range(3)],
    "partmanip@sliders24": [HERE / f"partmanip-sliders24_s{s}.pt" for s in range(3)],
}


def main() -> None:
    from hiddenkin.learning.policy import shipped_policy_path

    out = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/slider_focus")
    objs = [o for o in load_split("riddle") if o.params["edit"]["kind"] == "door_slides"]
    lines = [
        "Every `door_slides` ArticuRiddle door (9 sideways, 1 pull-out), Franka, 200 steps,",
        "one evaluation seed per training (seed s runs training s): episodes opened past",
        "0.2 m / whose final estimate has the right joint type.",
        "",
        "| Row | seed 0 | seed 1 | seed 2 | all |",
        "|---|---|---|---|---|",
    ]
    for row, cks in ROWS.items():
        cells, opened, typed = [], 0, 0
        for seed, ck in enumerate(cks):
            ck = shipped_policy_path() if ck == "shipped" else ck
            p = run_learned(row, ck, "riddle", "door", seed, None, out, "franka", objects=objs)
            recs = read_jsonl(p)
            o, t = sum(r["success"] for r in recs), sum(r["type_correct"] for r in recs)
            opened, typed = opened + o, typed + t
            cells.append(f"{o} / {t} of {len(recs)}")
        lines.append(f"| {row} | {' | '.join(cells)} | {opened} / {typed} of {len(objs) * 3} |")
    (HERE / "focus.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
