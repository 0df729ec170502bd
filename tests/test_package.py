"""The package as users get it: the wheel installed outside the source tree, and the
documentation site built with warnings as errors (``pytest -m package``; ``.ci/run`` runs
these after the default suite).

The wheel test installs the built wheel (no dependencies) into a new venv that sees the
dependencies of the running one through a ``.pth`` line (so nothing is downloaded and the
editable install of the source tree is not on its path), then runs the command line, the
Gymnasium id, ``train`` from its packaged config and the compiled kernels as an unprivileged
user for whom site-packages is read-only: numba's cache must go elsewhere and be reused.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.package

SMOKE = """
import json, sys
import gymnasium as gym
import intermittent_env
env = gym.make("IntermittentMAS-v0", action_type="target")
obs, info = env.reset(seed=0)
env.action_space.seed(0)
for _ in range(3):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
print(json.dumps({"file": intermittent_env.__file__, "version": intermittent_env.__version__,
                  "shape": list(obs.shape), "reward": float(reward)}))
"""


def _read_only(site: Path) -> list[str]:
    """A command prefix under which ``site`` is a read-only file system (a bind mount in a
    user and mount namespace; where there are none and we are not root, file modes do)."""
    if shutil.which("unshare") and subprocess.run(["unshare", "-rm", "true"],
                                                  capture_output=True).returncode == 0:
        return ["unshare", "-rm", "sh", "-c", 'mount --bind -o ro "$0" "$0" && exec "$@"',
                str(site)]
    if os.geteuid() != 0:
        subprocess.run(["chmod", "-R", "a-w", str(site)], check=True)
        return []
    pytest.fail("cannot make site-packages read-only here: no user namespaces (unshare -rm) "
                "and running as root")


def _run(prefix: list[str], cmd: list[str], cwd: Path, env: dict[str, str]) -> str:
    done = subprocess.run([*prefix, *cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, f"{cmd} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "build", "--outdir", str(dist), str(ROOT)],
                   check=True, capture_output=True, timeout=900)
    wheels = list(dist.glob("intermittent_mas-*.whl"))
    sdists = list(dist.glob("intermittent_mas-*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, list(dist.iterdir())
    return wheels[0]


def test_wheel_works_outside_the_source_tree(wheel: Path, tmp_path: Path) -> None:
    import zipfile

    names = zipfile.ZipFile(wheel).namelist()
    for data in ("intermittent_env/scenarios/presets.py",
                 "training/configs/ppo.yaml", "training/configs/maskable-ppo.yaml",
                 "intermittent_env/py.typed"):
        assert any(n.endswith(data) for n in names), f"{data} not in the wheel"
    assert not any(n.startswith(("tests/", "docs/", "benchmarks/")) for n in names)

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True, clear=True)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.check_output(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        text=True).strip())
    # the running venv's dependencies, without its .pth files (the editable finder)
    (site / "outer_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([python, "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel],
                   check=True, capture_output=True, timeout=600)
    work = tmp_path / "work"
    work.mkdir()
    home = tmp_path / "home"
    home.mkdir()
    ro = _read_only(site)
    env = {"PATH": f"{env_dir / 'bin'}:/usr/bin:/bin", "HOME": str(home),
           "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}
    env |= {k: v for k, v in os.environ.items() if k.startswith("OPENBLAS_")}

    first = json.loads(_run(ro, [str(python), "-c", SMOKE], work, env))
    assert Path(first["file"]).is_relative_to(site), first["file"]
    assert first["version"] == wheel.name.split("-")[1]
    assert first["shape"] == [107]
    cache = home / ".cache" / "intermittent-mas" / "numba"
    cached = sorted(cache.rglob("*.nbi"))
    assert cached, f"numba cached nothing in {cache}"
    assert not list(site.rglob("*.nbi")), "numba wrote into the read-only site-packages"
    again = json.loads(_run(ro, [str(python), "-c", SMOKE], work, env))
    assert again == first  # the same trajectory from the cached kernels
    assert sorted(cache.rglob("*.nbi")) == cached  # loaded, not compiled anew

    cli = env_dir / "bin" / "intermittent-mas"
    out = _run(ro, [str(cli), "reproduce", "--scenario", "paper-1", "--max-steps", "5",
                    "--out", "reproduce"], work, env)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["steps"] == 5
    assert (work / "reproduce" / "summary.json").is_file()
    _run(ro, [str(cli), "train", "--algo", "ppo", "--env", "IntermittentMAS-v0", "--timesteps",
              "64", "--seed", "0", "--out", "run"], work, env)
    assert (work / "run" / "model.zip").is_file()
    assert (work / "run" / "config.yaml").is_file()


def test_documentation_builds_without_warnings(tmp_path: Path) -> None:
    """The site: every page, the API reference and the gallery (each example executed)."""
    out = tmp_path / "html"
    done = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-b", "html", "-q",
         str(ROOT / "docs"), str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=1800,
        env=os.environ | {"MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-5000:]
    for page in ("index.html", "environments/leader.html", "mtl.html", "expert.html",
                 "api/index.html", "gallery/index.html", "changelog.html"):
        assert (out / page).is_file(), page
    examples = sorted((ROOT / "examples").glob("[0-9][0-9]_*.py"))
    assert len(examples) >= 5
    for example in examples:
        html = (out / "gallery" / f"{example.stem}.html").read_text()
        assert "sphx-glr-script-out" in html, f"{example.name} printed nothing at build time"
