"""The lab as a user meets it: JupyterLab starts clean, notebooks never write into tracked files."""
import os
import subprocess
import sys

from deburr_lab import paths


def test_jupyterlab_needs_no_build():
    # An extension that needs a build makes JupyterLab open with the "Build Recommended" dialog
    # (dash's JupyterLab 2 source extension did; scripts/bootstrap.sh removes it).
    out = subprocess.run([sys.executable, "-m", "jupyter", "labextension", "list"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    text = out.stdout + out.stderr
    assert "jupyterlab-jupytext" in text          # the listing really ran
    assert "build recommended" not in text.lower(), text


def test_default_figure_folder_is_scratch(monkeypatch):
    monkeypatch.delenv("DEBURR_LAB_FIGURES", raising=False)
    assert paths.figures_dir().resolve() != paths.REPO_FIGURES.resolve()
    monkeypatch.setenv("DEBURR_LAB_FIGURES", str(paths.REPO_FIGURES))
    assert paths.figures_dir().resolve() == paths.REPO_FIGURES.resolve()


def test_figures_command_defaults_to_the_repository_folder():
    from deburr_lab.figures.__main__ import main

    # --list parses the arguments without writing anything; the default --out is figures/.
    assert main(["--list"]) == 0
    env = dict(os.environ)
    env.pop("DEBURR_LAB_FIGURES", None)
    out = subprocess.run([sys.executable, "-m", "deburr_lab.figures", "--help"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert "repository's figures/" in out.stdout
