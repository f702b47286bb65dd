"""benchmarks/mve_summary.py on hand-written run folders: when a cell reaches the model-free
score, its model's errors and its cost are read from its metrics."""

from pathlib import Path

from commandline import benchmark_module


def _module():
    return benchmark_module("mve_summary")


def _run(folder: Path, scores, errors=None, final=0.5, update_s=0.2):
    folder.mkdir(parents=True)
    lines = ["step,metric,value,wall_time"]
    for step, score in scores.items():
        lines.append(f"{step},eval/normalized_score,{score},0")
        lines.append(f"{step},time/update_s,{update_s},0")
        for h, err in (errors or {}).items():
            lines.append(f"{step},train/model/position_error_{h},{err},0")
    lines.append(f"{max(scores)},final/normalized_score,{final},0")
    (folder / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_the_row_of_a_cell_that_reaches_the_model_free_score_early(tmp_path):
    ms = _module()
    study = tmp_path / "mve_n3"
    for seed in (0, 1):
        _run(study / "model_free" / f"seed{seed}", {10_000: 0.2, 20_000: 0.4, 30_000: 0.6})
        _run(
            study / "gn_h3" / f"seed{seed}",
            {10_000: 0.3, 20_000: 0.6, 30_000: 0.7},
            errors={1: 0.01, 3: 0.04 + 0.02 * seed},
            final=0.6 + 0.1 * seed,
            update_s=0.5,
        )
    rows = ms.summarize(tmp_path, "mve_n3").splitlines()
    assert "reaches model-free's end (0.60) at" in rows[0]
    free = next(r for r in rows if r.startswith("| model_free |"))
    gn = next(r for r in rows if r.startswith("| gn_h3 |"))
    assert "| 30k |" in free and "| - / - | 0.200 |" in free
    assert "| 0.65 [0.60, 0.70] |" in gn and "| 20k |" in gn  # in 2/3 of the frames
    assert "| 0.010 / 0.050 | 0.500 |" in gn  # the H-step error is the 3-step one
