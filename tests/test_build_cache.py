"""The compile cache's machine key: builds for this machine's CPU are never handed to another."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from forgepath.control.hybrid import compiled_function
from forgepath.control.hybrid.controller import HybridController
from forgepath.robots.build_cache import find_compiler, native_cpu


@pytest.fixture
def compiler() -> str:
    found = find_compiler("c")
    if found is None:
        pytest.fail("the tests need a C compiler (gcc)")
    return found


def test_native_cpu_is_a_cpu_the_compiler_takes_back(compiler, tmp_path):
    cpu = native_cpu(compiler)
    assert cpu and cpu != "native"
    source = tmp_path / "probe.c"
    source.write_text("int main(void) { return 0; }\n")
    subprocess.run([compiler, f"-march={cpu}", str(source), "-o", str(tmp_path / "probe")], check=True)


def test_a_compiler_without_march_native_gives_none(compiler, tmp_path):
    fake = tmp_path / "old-cc"
    fake.write_text(f'#!/bin/sh\nfor a in "$@"; do [ "$a" = -march=native ] && exit 1; done\nexec {compiler} "$@"\n')
    fake.chmod(0o755)
    assert native_cpu(str(fake)) is None


def test_the_cache_key_holds_the_cpu(compiler, tmp_path, monkeypatch):
    monkeypatch.setenv("FORGEPATH_CACHE_DIR", str(tmp_path / "cache"))
    built: list[Path] = []

    def build(_compiler: str, path: Path) -> None:
        path.write_bytes(b"library")
        built.append(path)

    here = compiled_function.cached_library("probe", b"same sources and flags", build)
    again = compiled_function.cached_library("probe", b"same sources and flags", build)
    monkeypatch.setattr(compiled_function, "native_cpu", lambda _compiler: "another-cpu")
    elsewhere = compiled_function.cached_library("probe", b"same sources and flags", build)
    assert here == again and built == [here, elsewhere]
    assert elsewhere != here


def test_the_controller_builds_without_march_native_when_that_build_fails(compiler, smec6, tmp_path, monkeypatch,
                                                                          caplog):  # fmt: skip
    # a compiler that names this CPU but cannot build for it (an assembler older than the compiler)
    fake = tmp_path / "cc-without-assembler"
    fake.write_text(f"""#!/bin/sh
for a in "$@"; do [ "$a" = "-###" ] && exec {compiler} "$@"; done
for a in "$@"; do [ "$a" = -march=native ] && {{ echo "cc: error: no such instruction: vpdpbusd" >&2; exit 1; }}; done
exec {compiler} "$@"
""")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("FORGEPATH_CACHE_DIR", str(tmp_path / "cache"))
    assert native_cpu(str(fake)) == native_cpu(compiler)
    with caplog.at_level("WARNING"):
        controller = HybridController(smec6)
    assert "(-march=native) failed (cc: error: no such instruction: vpdpbusd)" in caplog.text
    assert controller.binding.library.exists()
