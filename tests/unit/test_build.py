"""The build's staleness check, without building an FMU.

``ensure_built`` rebuilds an FMU only when it is missing or the
fingerprint stored in it differs from the sources'; ``build_fmu`` is
replaced by a recorder that writes a fake zip, with or without the
fingerprint entry.
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from pathfollow.fmus import build


def fake_fmu(path: Path, stamp: str | None) -> None:
    """A zip standing in for an FMU, with the fingerprint entry if ``stamp``."""
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", "<fmiModelDescription/>")
        if stamp is not None:
            archive.writestr(build._FINGERPRINT_ENTRY, stamp)


@pytest.fixture
def builds(monkeypatch):
    """Replace build_fmu by a recorder writing a current fake FMU; return the calls."""
    calls: list[tuple[str, Path]] = []

    def recorder(model: str, out_dir) -> Path:
        calls.append((model, Path(out_dir)))
        target = Path(out_dir) / f"{model}.fmu"
        fake_fmu(target, build.fingerprint())
        return target

    monkeypatch.setattr(build, "build_fmu", recorder)
    return calls


def test_missing_fmus_are_built_and_current_ones_kept(tmp_path, builds):
    paths = build.ensure_built(["Unicycle", "UnicycleTFL"], tmp_path)
    assert builds == [("Unicycle", tmp_path), ("UnicycleTFL", tmp_path)]
    assert paths == {"Unicycle": tmp_path / "Unicycle.fmu",
                     "UnicycleTFL": tmp_path / "UnicycleTFL.fmu"}
    builds.clear()
    assert build.ensure_built(["Unicycle", "UnicycleTFL"], tmp_path) == paths
    assert builds == []  # both current: nothing rebuilt


@pytest.mark.parametrize("stamp", [None, "0" * 64, ""], ids=["no entry", "other", "empty"])
def test_an_fmu_without_the_current_fingerprint_is_rebuilt(tmp_path, builds, stamp):
    fake_fmu(tmp_path / "Car.fmu", stamp)
    fake_fmu(tmp_path / "CarTFL.fmu", build.fingerprint())
    build.ensure_built(["Car", "CarTFL"], tmp_path)
    assert builds == [("Car", tmp_path)]


def test_a_file_that_is_not_a_zip_is_rebuilt(tmp_path, builds):
    (tmp_path / "Trailer.fmu").write_bytes(b"not a zip")
    build.ensure_built(["Trailer"], tmp_path)
    assert builds == [("Trailer", tmp_path)]
    assert zipfile.is_zipfile(tmp_path / "Trailer.fmu")


def test_every_registered_model_by_default(tmp_path, builds):
    from pathfollow.fmus.registry import model_names

    build.ensure_built(None, tmp_path)
    assert [model for model, _ in builds] == list(model_names())


def test_fingerprint_follows_the_sources(tmp_path, monkeypatch, builds):
    """A changed, added or renamed source changes the fingerprint, and the
    FMU built before is then stale; the same sources give the same one."""
    for package in ("plants", "controllers", "fmus"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text(f"# {package}\n")
    (tmp_path / "fmus" / "build").mkdir()  # build outputs are not sources
    monkeypatch.setattr(build, "_ROOT", tmp_path)
    first = build.fingerprint()
    assert build.fingerprint() == first and len(first) == 64
    (tmp_path / "fmus" / "build" / "stale.py").write_text("ignored = 1\n")
    assert build.fingerprint() == first

    out = tmp_path / "out"
    out.mkdir()
    build.ensure_built(["Unicycle"], out)
    assert len(builds) == 1
    build.ensure_built(["Unicycle"], out)
    assert len(builds) == 1  # unchanged sources: current

    law = tmp_path / "controllers" / "law.py"
    law.write_text("GAIN = 1\n")
    second = build.fingerprint()
    assert second != first
    law.write_text("GAIN = 2\n")
    third = build.fingerprint()
    assert third not in (first, second)
    law.rename(tmp_path / "controllers" / "other.py")
    assert build.fingerprint() not in (first, second, third)
    build.ensure_built(["Unicycle"], out)
    assert len(builds) == 2  # the source changed: rebuilt


@pytest.fixture
def layout(tmp_path, monkeypatch):
    """The package's sources in ``tmp_path/site/pathfollow``, as a wheel installs them."""
    root = tmp_path / "site" / "pathfollow"
    for package in ("plants", "controllers", "fmus"):
        (root / package).mkdir(parents=True)
        (root / package / "__init__.py").write_text(f"# {package}\n")
    monkeypatch.setattr(build, "_ROOT", root)
    monkeypatch.setattr(build, "_PACKAGE_DIR", root / "fmus")
    monkeypatch.delenv(build.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # platformdirs' on Linux
    return root


def test_an_installed_package_builds_into_the_users_cache_by_version(tmp_path, layout):
    folder = build.build_dir()
    assert folder == tmp_path / "cache" / "pathfollow" / "fmus" / build.fingerprint()[:16]
    (layout / "controllers" / "law.py").write_text("GAIN = 1\n")  # another version
    other = build.build_dir()
    assert other != folder and other.parent == folder.parent


def test_a_source_checkout_builds_into_fmus_build(layout):
    (layout / "pyproject.toml").write_text("[project]\nname = 'pathfollow-fmu'\n")
    assert build.build_dir() == layout / "fmus" / "build"


def test_the_environment_overrides_the_checkout_and_an_explicit_folder_everything(
        tmp_path, layout, monkeypatch):
    (layout / "pyproject.toml").write_text("[project]\nname = 'pathfollow-fmu'\n")
    monkeypatch.setenv(build.CACHE_ENV, str(tmp_path / "shared"))
    assert build.build_dir() == tmp_path / "shared" / "fmus" / build.fingerprint()[:16]
    assert build.build_dir(tmp_path / "mine") == tmp_path / "mine"
    assert build.build_dir(str(tmp_path / "mine")) == tmp_path / "mine"


def test_ensure_built_builds_into_build_dir_by_default(tmp_path, layout, builds):
    build.build_dir().mkdir(parents=True)  # the recorder does not make it
    paths = build.ensure_built(["Unicycle"])
    assert builds == [("Unicycle", build.build_dir())]
    assert paths == {"Unicycle": build.build_dir() / "Unicycle.fmu"}


def test_a_folder_that_cannot_be_made_is_refused_before_building(tmp_path, monkeypatch):
    def no_build(*args, **kwargs):
        raise AssertionError("pythonfmu was called")

    monkeypatch.setattr(build.FmuBuilder, "build_FMU", no_build)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(build.BuildDirError) as raised:
        build.build_fmu("Unicycle", blocker / "fmus")
    assert str(blocker / "fmus") in str(raised.value)
    assert list(tmp_path.iterdir()) == [blocker]
