"""The documentation site: it builds with ``mkdocs build --strict``, every page exists, it needs no
network, and its examples run.

The build needs the ``docs`` extra (``pip install -e ".[docs]"``). Without it the build tests
are skipped; with ``MOBMAN_REQUIRE_DOCS=1`` in the environment (CI) they fail instead.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MKDOCS_YML = ROOT / "mkdocs.yml"
DOCS = ROOT / "docs"

#: Import names of what ``mkdocs.yml`` uses (the docs extra).
DOCS_MODULES = {
    "mkdocs": "mkdocs",
    "material": "mkdocs-material",
    "mkdocstrings": "mkdocstrings",
    "mkdocstrings_handlers.python": "mkdocstrings-python",
    "markdown_exec": "markdown-exec",
    "griffe_sphinx": "griffe-sphinx",
}

#: Modules whose API page the site must have (the package's documented surface).
API_MODULES = (
    "mobman_pin.model.robot",
    "mobman_pin.model.constraints",
    "mobman_pin.model.registry",
    "mobman_pin.model.ground",
    "mobman_pin.model.mecanum",
    "mobman_pin.model.mecanum_ground",
    "mobman_pin.control.holonomic",
    "mobman_pin.control.traction",
    "mobman_pin.control.self_collision",
    "mobman_pin.control.collision_geometry",
    "mobman_pin.model.terms",
    "mobman_pin.model.symbolic",
    "mobman_pin.model.step_model",
    "mobman_pin.control.redundancy",
    "mobman_pin.control.fuzzy",
    "mobman_pin.control.backstepping",
    "mobman_pin.control.task_space",
    "mobman_pin.control.parts",
    "mobman_pin.control.controller",
    "mobman_pin.control.limits",
    "mobman_pin.control.trajectory",
    "mobman_pin.sim.scenario",
    "mobman_pin.sim.presets",
    "mobman_pin.sim.configs",
    "mobman_pin.sim.assembly",
    "mobman_pin.sim.plant",
    "mobman_pin.sim.engine.program",
    "mobman_pin.sim.engine.program_cache",
    "mobman_pin.sim.engine.compiler",
    "mobman_pin.sim.engine.loading",
    "mobman_pin.sim.engine.rolled",
    "mobman_pin.sim.engine.first_run",
    "mobman_pin.sim.step_record",
    "mobman_pin.sim.simulate",
    "mobman_pin.sim.compiled_loops",
    "mobman_pin.sim.run_recording",
    "mobman_pin.sim.result",
    "mobman_pin.sim.mjcf",
    "mobman_pin.sim.mujoco_plant",
    "mobman_pin.sim.mujoco_loop",
    "mobman_pin.viz.figures",
    "mobman_pin.viz.html",
    "mobman_pin.viz.scene",
    "mobman_pin.viz.page",
    "mobman_pin.studies.reproduce",
    "mobman_pin.studies.runs",
    "mobman_pin.studies.claims",
    "mobman_pin.studies.sweeps",
    "mobman_pin.studies.builtin",
)


def _missing_docs_modules() -> list[str]:
    missing = []
    for module, dist in DOCS_MODULES.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:  # parent package missing
            found = False
        if not found:
            missing.append(dist)
    return missing


def _require_docs_tools() -> None:
    missing = _missing_docs_modules()
    if not missing:
        return
    reason = f"the docs tools are not installed ({', '.join(missing)}); pip install -e '.[docs]'"
    if os.environ.get("MOBMAN_REQUIRE_DOCS") == "1":
        pytest.fail(f"MOBMAN_REQUIRE_DOCS=1 but {reason}")
    pytest.skip(reason)


def _nav_pages() -> list[str]:
    """Every Markdown file named in the ``nav`` of mkdocs.yml, in order."""
    text = MKDOCS_YML.read_text(encoding="utf-8")
    try:
        import yaml
    except ModuleNotFoundError:  # a plain scan of the nav block
        nav = text.split("\nnav:", 1)[1]
        nav = re.split(r"\n(?=\S)", nav, maxsplit=1)[0]
        return re.findall(r"([\w./-]+\.md)\s*$", nav, flags=re.M)

    def walk(node):
        if isinstance(node, str):
            yield node
        elif isinstance(node, list):
            for item in node:
                yield from walk(item)
        elif isinstance(node, dict):
            for value in node.values():
                yield from walk(value)

    return [p for p in walk(yaml.safe_load(text)["nav"]) if p.endswith(".md")]


def _fenced_blocks(text: str, lang: str) -> list[str]:
    """The page's ``lang`` blocks, a snippet line (``--8<-- "path"``, pymdownx.snippets) replaced by
    the file it names, as the built page shows it."""
    pattern = rf"^```{re.escape(lang)}[ \t]*\n(.*?)^```[ \t]*$"
    blocks = [textwrap.dedent(b) for b in re.findall(pattern, text, flags=re.M | re.S)]
    snippet = re.compile(r'^--8<-- "([^"]+)"[ \t]*$', flags=re.M)
    return [snippet.sub(lambda m: (ROOT / m.group(1)).read_text(encoding="utf-8"), b) for b in blocks]


# --------------------------------------------------------------------------- structure


def test_nav_pages_exist():
    pages = _nav_pages()
    assert pages, "mkdocs.yml has no nav"
    assert len(pages) == len(set(pages)), f"a page is in the nav twice: {pages}"
    missing = [p for p in pages if not (DOCS / p).is_file()]
    assert not missing, f"pages in the nav of mkdocs.yml that do not exist under docs/: {missing}"


def test_nav_has_the_site_sections():
    pages = _nav_pages()
    for page in (
        "index.md",
        "getting-started.md",
        "model.md",
        "controllers.md",
        "reproduction.md",
        "performance.md",
        "studies.md",
        "cli.md",
        "api.md",
    ):
        assert page in pages, f"{page} is not in the nav of mkdocs.yml"


@pytest.mark.parametrize("module", API_MODULES)
def test_every_module_has_an_api_page(module):
    pages = [DOCS / p for p in _nav_pages()]
    directive = re.compile(rf"^:::\s+{re.escape(module)}\s*$", re.M)
    assert any(directive.search(p.read_text(encoding="utf-8")) for p in pages if p.is_file()), (
        f"no page in the nav renders '::: {module}'"
    )


def test_getting_started_shows_the_readme_commands():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    page = (DOCS / "getting-started.md").read_text(encoding="utf-8")
    commands = _fenced_blocks(readme, "bash")
    assert commands, "README.md has no ```bash block"
    shown = _fenced_blocks(page, "bash")
    for block in commands:
        assert block in shown, (
            "docs/getting-started.md must show README.md's command verbatim in a ```bash block:\n" + block
        )


def _pages_with_examples() -> list[str]:
    return [p for p in _nav_pages() if _fenced_blocks((DOCS / p).read_text(encoding="utf-8"), "python")]


#: Pages whose examples take over 10 s: in the slow group.
SLOW_EXAMPLES = (
    "studies.md",
    "extending.md",
    "robustness.md",
    "animation.md",
    "getting-started.md",
    "world.md",
)


def _run_script(code: str, folder: Path, name: str) -> subprocess.CompletedProcess:
    script = folder / name
    script.write_text(code, encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, str(script)], cwd=folder, env=env, capture_output=True, text=True, timeout=600
    )


@pytest.mark.parametrize(
    "page",
    # the pages whose examples take over 10 s (a sweep over a process pool, TIAGo runs, a browser
    # page) are in the slow group
    [pytest.param(p, marks=pytest.mark.slow) if p in SLOW_EXAMPLES else p for p in _pages_with_examples()],
)
def test_every_python_example_runs_as_a_saved_script(page, tmp_path):
    """The ```python blocks of a page, in order, saved as one script and run with ``python file.py``
    (not ``-c``: a process pool re-imports a saved script, which is how users run them)."""
    blocks = _fenced_blocks((DOCS / page).read_text(encoding="utf-8"), "python")
    proc = _run_script(
        "\n\n".join(blocks), tmp_path, "example_" + page.replace("/", "_").replace(".md", ".py")
    )
    assert proc.returncode == 0, f"the examples of {page} failed:\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr
    if page == "getting-started.md":
        assert (tmp_path / "out" / "animation.html").is_file()
        assert (tmp_path / "out" / "torques.png").is_file()


def test_a_sweep_script_without_the_main_guard_says_so(tmp_path):
    """Without ``if __name__ == "__main__":`` the pool's workers would re-run the script: one line instead."""
    code = "import mobman_pin\nmobman_pin.sweep([mobman_pin.paper_scenario(duration=0.01)])\n"
    proc = _run_script(code, tmp_path, "unguarded.py")
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("mobman_pin.errors.ConfigError:") and 'if __name__ == "__main__":' in last
    assert "BrokenProcessPool" not in proc.stderr


# --------------------------------------------------------------------------- the build


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built with ``mkdocs build --strict`` (warnings are errors)."""
    _require_docs_tools()
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "--config-file",
            str(MKDOCS_YML),
            "--site-dir",
            str(out),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if proc.returncode != 0:
        problems = [
            line
            for line in (proc.stdout + proc.stderr).splitlines()
            if line.startswith(("WARNING", "ERROR")) or "Error" in line or "Aborted" in line
        ]
        pytest.fail("mkdocs build --strict failed:\n" + "\n".join(problems or [proc.stdout, proc.stderr]))
    return out


@pytest.mark.slow  # the site is built once for them (~17 s)
def test_docs_build_strict(site):
    assert (site / "index.html").is_file()


@pytest.mark.slow  # the site is built once for them (~17 s)
def test_every_nav_page_is_built(site):
    missing = [p for p in _nav_pages() if not (site / p).with_suffix(".html").is_file()]
    assert not missing, f"nav pages missing from the built site: {missing}"


@pytest.mark.slow  # the site is built once for them (~17 s)
def test_site_loads_nothing_from_the_network(site):
    """No web fonts, CDN scripts or stylesheets: the site must work offline, from file://."""
    remote = re.compile(
        r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*["']?(?:https?:)?//""", re.I
    )
    offenders = {}
    for page in site.rglob("*.html"):
        hits = remote.findall(page.read_text(encoding="utf-8"))
        # <link rel="canonical"> and the like are not loads, but mkdocs emits none without site_url.
        if hits:
            offenders[str(page.relative_to(site))] = len(hits)
    assert not offenders, f"pages that load remote resources: {offenders}"


@pytest.mark.slow  # the site is built once for them (~17 s)
def test_generated_reference_is_complete(site):
    """The CLI page lists every subcommand and option; the API overview every public name."""
    import mobman_pin
    from mobman_pin import cli

    parser = (getattr(cli, "build_parser", None) or cli._build_parser)()
    cli_html = (site / "cli.html").read_text(encoding="utf-8")
    subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sub in subs.choices.items():
        assert f"mobman-pin {name}" in cli_html
        for action in sub._actions:
            for option in action.option_strings:
                assert option in cli_html, f"cli.html does not document {name} {option}"
    api_html = (site / "api.html").read_text(encoding="utf-8")
    for name in mobman_pin.__all__:
        assert f"<code>{name}</code>" in api_html, f"api.html does not list mobman_pin.{name}"


@pytest.mark.slow  # the site is built once for them (~17 s)
def test_equations_are_typeset_offline(site):
    """The equations are MathML in the built pages (typeset at build time, no script), none is left
    as LaTeX source, and eq. 13 reads as written: J̄ = Q⁻¹ Jᵀ (J Q⁻¹ Jᵀ)⁻¹."""
    for page, at_least in (("model.html", 5), ("controllers.html", 10)):
        html = (site / page).read_text(encoding="utf-8")
        assert html.count("<math") >= at_least, page
        text = re.sub(r"<(pre|code)\b.*?</\1>", "", html, flags=re.S)
        assert "$$" not in text and "\\(" not in text and "MOBMANMATH" not in text, page
    html = (site / "controllers.html").read_text(encoding="utf-8")
    eq13 = next(m for m in re.findall(r"<math\b.*?</math>", html, re.S) if "(eq.&#x000A0;13)" in m)
    q_inverse = "<msup><mi>Q</mi><mrow><mo>&#x02212;</mo><mn>1</mn></mrow></msup>"
    assert eq13.count(q_inverse) == 2 and "<mover><mi>J</mi>" in eq13
