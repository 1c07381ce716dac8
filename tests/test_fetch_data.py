"""`make data` (scripts/fetch_data.py) against a local git repository the test creates: a sparse fetch of the
listed files at a pinned commit, resumable, every file checked, a mismatched one refused by name."""
from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "fetch_data.py"


def _git(*args, cwd):
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                   env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
                        "GIT_COMMITTER_EMAIL": "t@t", "HOME": str(cwd), "PATH": "/usr/bin:/bin"})


def _upstream(tmp_path: Path) -> tuple[Path, str, dict[str, bytes]]:
    up = tmp_path / "upstream"
    files = {"dataset/part-1/data/a.bvh": b"HIERARCHY a\n", "dataset/part-1/data/b.bvh": b"HIERARCHY b\n",
             "dataset/part-2/LICENSE": b"CC BY-NC 4.0\n", "dataset/part-2/aside/held_out.bvh": b"kept aside\n"}
    for name, data in files.items():
        (up / name).parent.mkdir(parents=True, exist_ok=True)
        (up / name).write_bytes(data)
    _git("init", "-q", cwd=up)
    _git("config", "uploadpack.allowFilter", "true", cwd=up)
    _git("config", "uploadpack.allowAnySHA1InWant", "true", cwd=up)
    _git("add", ".", cwd=up)
    _git("commit", "-q", "-m", "data", cwd=up)
    sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=up, check=True, capture_output=True, text=True).stdout.strip()
    (up / "dataset/part-1/data/a.bvh").write_bytes(b"changed later\n")  # a later commit the pin must not see
    _git("commit", "-q", "-am", "later", cwd=up)
    return up, sha, files


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=120)


def test_fetches_the_listed_files_at_the_pinned_commit_and_refuses_a_mismatch(tmp_path):
    up, sha, files = _upstream(tmp_path)
    wanted = {n: d for n, d in files.items() if "aside" not in n}
    sums = tmp_path / "sha256.txt"
    sums.write_text("".join(f"{hashlib.sha256(d).hexdigest()}  {n}\n" for n, d in wanted.items()))
    dest = tmp_path / "data" / "bandai_namco_motion"
    r = _run("--dest", dest, "--repo", f"file://{up}", "--commit", sha, "--checksums", sums)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "3 files verified" in r.stdout
    for n, d in wanted.items():
        assert (dest / n).read_bytes() == d  # the pinned commit's content, not the later one
    assert not (dest / "dataset/part-2/aside/held_out.bvh").exists()  # only the listed files
    # resumable: a removed file is fetched again by the same command
    (dest / "dataset/part-1/data/b.bvh").unlink()
    r = _run("--dest", dest, "--repo", f"file://{up}", "--commit", sha, "--checksums", sums)
    assert r.returncode == 0 and (dest / "dataset/part-1/data/b.bvh").read_bytes() == files["dataset/part-1/data/b.bvh"]
    # a file that does not match its checksum is refused by name
    sums.write_text(sums.read_text().replace(hashlib.sha256(files["dataset/part-2/LICENSE"]).hexdigest(), "0" * 64))
    r = _run("--dest", dest, "--repo", f"file://{up}", "--commit", sha, "--checksums", sums)
    assert r.returncode == 1 and "checksum mismatch: dataset/part-2/LICENSE" in r.stderr, r.stderr


def test_the_shipped_checksums_match_the_shared_data(shared_data):
    """The repository's manifest describes the data the tests and the shipped models use."""
    r = _run("--verify-only", "--dest", shared_data / "bandai_namco_motion")
    assert r.returncode == 0, r.stderr
    assert "1004 files verified" in r.stdout
