"""`python -m build` makes a wheel and an sdist that install into a fresh venv (without network:
the dependencies come from this venv's site-packages) and give `import jaxbt, sims, train` and
`jaxbt --help`, never importing torch or brax."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ("import sys, jaxbt, sims, train; "
         "assert 'torch' not in sys.modules and 'brax' not in sys.modules; "
         "print(jaxbt.__version__, jaxbt.__file__)")


def run(*cmd: str | Path, cwd: Path) -> str:
    done = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, f"{cmd} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def source_copy(dest: Path) -> Path:
    """The working tree's files (tracked and untracked, not ignored) copied to dest."""
    files = run("git", "ls-files", "-co", "--exclude-standard", cwd=ROOT).split("\n")
    for name in filter(None, files):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def fresh_venv(path: Path) -> Path:
    """A venv that sees this venv's packages through a path entry (not a site dir, so the
    editable jaxbt install's finder stays inactive)."""
    run(sys.executable, "-m", "venv", "--without-pip", path, cwd=path.parent)
    python = path / "bin" / "python"
    site = run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])",
               cwd=path.parent).strip()
    Path(site, "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return python


@pytest.mark.packaging
def test_wheel_and_sdist_build_install_and_run(tmp_path: Path) -> None:
    if shutil.which("git") is None:
        pytest.skip("needs git to list the working tree")
    src = source_copy(tmp_path / "src")
    dist = tmp_path / "dist"
    run(sys.executable, "-m", "build", "--no-isolation", "--skip-dependency-check",
        "--outdir", dist, src, cwd=tmp_path)
    wheels, sdists = list(dist.glob("*.whl")), list(dist.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1
    import jaxbt

    assert wheels[0].name.startswith(f"jaxbt-{jaxbt.__version__}-")
    listing = run(sys.executable, "-m", "zipfile", "-l", wheels[0], cwd=tmp_path)
    assert "jaxbt/py.typed" in listing and "jaxbt/xml.py" in listing
    assert "sims/py.typed" in listing and "train/py.typed" in listing
    assert "tests/" not in listing
    for artifact in (wheels[0], sdists[0]):
        venv = tmp_path / f"venv_{artifact.suffix.strip('.')}"
        python = fresh_venv(venv)
        run(python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed",
            "--no-build-isolation", artifact, cwd=tmp_path)
        out = run(python, "-c", SMOKE, cwd=tmp_path)
        assert out.startswith(jaxbt.__version__) and str(venv) in out
        assert "usage" in run(venv / "bin" / "jaxbt", "--help", cwd=tmp_path).lower()
