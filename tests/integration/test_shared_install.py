"""A shared, read-only install: the FMUs are built into the user's cache, never into it.

The wheel is built from this checkout (offline: no build isolation, no
index) and installed without dependencies into a fresh virtual
environment, whose ``.pth`` file reaches the test environment's packages
(numpy, fmpy, pythonfmu, ...) but not its editable install of this
project. The environment is then made read-only and the ``pathfollow``
command it installed runs as another user (``nobody``) when the tests run
as root, who ignores permissions, or else as this user. HOME, the XDG
cache folder and TMPDIR point into a temporary folder.
"""
from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest

from pathfollow.cli import DEMO_SCENARIO
from pathfollow.results import read_csv
from pathfollow.scenarios import SCENARIO_DIR
from pathfollow.ssp.reader import open_system

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
NOBODY = 65534
KEY = re.compile(r"[0-9a-f]{16}")
"""The name of a version's folder in the cache (the start of the sources' fingerprint)."""


def _sources(destination: Path) -> Path:
    """Copy what the wheel is built from (pyproject's packages and readme) to ``destination``.

    The build writes ``build/`` and ``*.egg-info`` beside the sources: into
    this copy, not into the checkout.
    """
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    linked = {link.resolve().name for link in (ROOT / "pathfollow").iterdir() if link.is_symlink()}
    destination.mkdir()
    for name in ("pyproject.toml", project["project"]["readme"]):
        shutil.copy2(ROOT / name, destination / name)
    for folder in sorted({"pathfollow", *linked}):  # the links stay links, as in a clone
        shutil.copytree(ROOT / folder, destination / folder, symlinks=True,
                        ignore=shutil.ignore_patterns("__pycache__", "build", "*.fmu"))
    return destination


def _tree(folder: Path) -> dict[str, tuple[int, int, int]]:
    """Every entry below ``folder``: mode, size, modification time."""
    found = {}
    for path in [folder, *folder.rglob("*")]:
        info = path.lstat()
        found[str(path.relative_to(folder))] = (info.st_mode, info.st_size, info.st_mtime_ns)
    return found


@dataclass
class Install:
    folder: Path
    """The temporary folder holding the environment and the users' homes."""
    venv: Path
    snapshot: dict[str, tuple[int, int, int]]

    @property
    def command(self) -> str:
        return str(self.venv / "bin" / "pathfollow")


@dataclass
class User:
    """Who runs the command: ``prefix`` before it, ``uid`` to give folders to (None: us)."""

    prefix: list[str]
    uid: int | None

    def folder(self, path: Path) -> Path:
        """Make ``path``, this user's."""
        path.mkdir(parents=True, exist_ok=True)
        if self.uid is not None:
            os.chown(path, self.uid, self.uid)
        return path

    def home(self, install: Install, name: str) -> Path:
        home = self.folder(install.folder / "homes" / name)
        for sub in ("tmp", "work"):
            self.folder(home / sub)
        return home

    def run(self, install: Install, home: Path, *args: str, env: dict[str, str] | None = None,
            wait: bool = True):
        command = [*self.prefix, install.command, *args]
        environment = {"PATH": os.environ.get("PATH", os.defpath), "HOME": str(home),
                       "XDG_CACHE_HOME": str(home / ".cache"), "TMPDIR": str(home / "tmp"),
                       "LANG": "C.UTF-8", **(env or {})}
        if not wait:
            return subprocess.Popen(command, cwd=home / "work", env=environment, text=True,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        return subprocess.run(command, cwd=home / "work", env=environment, text=True,
                              capture_output=True, timeout=300)


def _make_writable(folder: Path) -> None:
    for path in [folder, *folder.rglob("*")]:
        if path.is_dir() and not path.is_symlink():
            path.chmod(path.stat().st_mode | stat.S_IWUSR)


@pytest.fixture(scope="module")
def install():
    folder = Path(tempfile.mkdtemp(prefix="pathfollow-shared-"))
    folder.chmod(0o755)  # another user must reach the environment and the homes
    try:
        source = _sources(folder / "source")
        pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
        subprocess.run([*pip, "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                        "--no-index", "--wheel-dir", str(folder / "wheel"), str(source)],
                       check=True, capture_output=True, timeout=300)
        (wheel,) = (folder / "wheel").glob("pathfollow_fmu-*.whl")
        venv = folder / "venv"
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                       timeout=120)
        python = venv / "bin" / "python"
        site = subprocess.run([str(python), "-c", "import sysconfig; "
                               "print(sysconfig.get_path('purelib'))"], check=True,
                              capture_output=True, text=True).stdout.strip()
        # A path in a .pth is added to sys.path, its own .pth files are not read: the
        # test environment's editable install of this project stays out.
        ours = dict.fromkeys([sysconfig.get_path("purelib"), sysconfig.get_path("platlib")])
        (Path(site) / "test-environment.pth").write_text("".join(f"{p}\n" for p in ours))
        subprocess.run([*pip, "--python", str(python), "install", "--quiet", "--no-deps",
                        "--no-index", str(wheel)], check=True, capture_output=True, timeout=300)
        assert not (Path(site) / "pathfollow" / "fmus" / "build").exists()
        subprocess.run(["chmod", "-R", "a-w", str(venv)], check=True)
        yield Install(folder, venv, _tree(venv))
    finally:
        _make_writable(folder)
        shutil.rmtree(folder)


@pytest.fixture(scope="module")
def user(install) -> User:
    if os.geteuid() != 0:
        return User([], None)
    nobody = ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]
    probe = subprocess.run([*nobody, str(install.venv / "bin" / "python"), "-c",
                            "import numpy, fmpy, pythonfmu, pathfollow.cli"],
                           capture_output=True, text=True, cwd="/")
    if probe.returncode == 0:
        return User(nobody, NOBODY)
    # The test environment is out of other users' reach (a checkout under /root): run
    # as root, but without the capabilities by which root ignores permissions.
    return User(["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"], None)


def models(scenario: str) -> list[str]:
    with open_system(SCENARIO_DIR / f"{scenario}.ssd") as system:
        return sorted(Path(c.source).name for c in system.components)


def built(folder: Path) -> list[str]:
    """The FMUs in ``folder``, each checked to be a whole FMU."""
    names = []
    for path in sorted(folder.iterdir()):
        assert path.suffix == ".fmu", path  # no partial file left
        with zipfile.ZipFile(path) as archive:
            assert archive.testzip() is None and "modelDescription.xml" in archive.namelist()
        names.append(path.name)
    return names


def version_folder(cache: Path) -> Path:
    (folder,) = (cache / "fmus").iterdir()
    assert KEY.fullmatch(folder.name), folder
    return folder


def test_demo_from_a_read_only_install_builds_into_the_users_cache(install, user):
    home = user.home(install, "demo")
    done = user.run(install, home, "demo", "--out", str(home / "work" / "results"))
    assert done.returncode == 0, done.stderr
    cache = version_folder(home / ".cache" / "pathfollow")
    assert built(cache) == models(DEMO_SCENARIO)
    columns, rows = read_csv(home / "work" / "results" / f"{DEMO_SCENARIO}.csv")
    assert "plant.px" in columns and rows.shape[0] > 1
    assert _tree(install.venv) == install.snapshot  # nothing written into the install


def test_a_cache_that_cannot_be_written_is_refused_in_one_line_naming_it(install, user):
    home = user.home(install, "read-only-cache")
    cache = user.folder(home / ".cache")
    cache.chmod(0o555)
    done = user.run(install, home, "run", "unicycle_tfl_circle", "--stop-time", "0.1",
                    "--output", "r.csv")
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.splitlines()) == 1, done.stderr
    assert str(cache / "pathfollow" / "fmus") in done.stderr  # the folder it could not make
    assert "--build-dir" in done.stderr and "PATHFOLLOW_CACHE" in done.stderr  # the ways out
    assert not (home / "work" / "r.csv").exists()
    assert _tree(install.venv) == install.snapshot


def test_pathfollow_cache_is_honoured_by_two_processes_at_once(install, user):
    """A cache shared by jobs: both build the same FMUs there at the same time."""
    home = user.home(install, "shared-cache")
    shared = user.folder(home / "shared")
    env = {"PATHFOLLOW_CACHE": str(shared)}
    runs = [user.run(install, home, "run", "unicycle_tfl_circle", "--stop-time", "0.1",
                     "--output", f"r{k}.csv", env=env, wait=False) for k in range(2)]
    for process in runs:
        _, err = process.communicate(timeout=300)
        assert process.returncode == 0, err
    assert built(version_folder(shared)) == models("unicycle_tfl_circle")
    assert not (home / ".cache" / "pathfollow").exists()  # not the user's cache
    for k in range(2):
        assert read_csv(home / "work" / f"r{k}.csv")[1].shape[0] == 11


def test_build_dir_is_honoured_over_the_environment(install, user):
    home = user.home(install, "build-dir")
    mine = home / "work" / "fmus"
    done = user.run(install, home, "run", "unicycle_tfl_circle", "--stop-time", "0.1",
                    "--output", "r.csv", "--build-dir", str(mine),
                    env={"PATHFOLLOW_CACHE": str(home / "unused")})
    assert done.returncode == 0, done.stderr
    assert built(mine) == models("unicycle_tfl_circle")
    assert not (home / "unused").exists() and not (home / ".cache" / "pathfollow").exists()
