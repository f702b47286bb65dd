import pytest
import torch

from marl_gn.io import atomic_save, file_in_the_way


def test_atomic_save_leaves_the_old_file_when_writing_fails(tmp_path):
    path = atomic_save({"v": torch.ones(1)}, tmp_path / "c.pt")

    class Boom:
        def __reduce__(self):
            raise RuntimeError("killed while writing")

    with pytest.raises(RuntimeError, match="killed while writing"):
        atomic_save({"v": Boom()}, path)
    assert torch.equal(torch.load(path, weights_only=True)["v"], torch.ones(1))
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]


def test_a_resume_removes_the_temporary_file_of_a_killed_write(tmp_path, marl_gn):
    run_dir = tmp_path / "run"
    from commandline import TINY

    out = marl_gn("train", "spread_maddpg", *TINY, f"run.dir={run_dir}", "--no-progress")
    assert out.returncode == 0, out.stderr
    stale = run_dir / ".checkpoint.pt.k1ll3d.tmp"  # what a SIGKILL during atomic_save leaves
    stale.write_bytes(b"\0" * 1000)
    out = marl_gn("train", "--resume", str(run_dir), "control.total_frames=250", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert not stale.exists() and (run_dir / "checkpoint.pt").is_file()


def test_a_file_in_the_way_of_a_folder_is_found_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    assert file_in_the_way(tmp_path / "afile" / "o.png") == tmp_path / "afile"
    assert file_in_the_way(tmp_path / "afile" / "deeper" / "o.png") == tmp_path / "afile"
    assert file_in_the_way(tmp_path / "new" / "deeper" / "o.png") is None  # folders to make
    assert file_in_the_way(tmp_path / "afile") is None  # the file itself is replaced
