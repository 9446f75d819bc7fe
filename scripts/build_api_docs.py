"""Build the API reference from the docstrings with pdoc; exit 1 naming every warning.

Usage (from the repository root, ``pip install '.[docs]'`` first)::

    python scripts/build_api_docs.py            # HTML in docs/api/ (not committed: .gitignore)
    python scripts/build_api_docs.py -o DIR     # somewhere else (.ci/run: a temporary directory)

pdoc imports every module of the package and renders its numpydoc docstrings; a module that cannot be imported, a
docstring it cannot parse or a broken cross-reference is a warning, and a warning fails the build.
"""

from __future__ import annotations

import argparse
import pkgutil
import sys
import time
import warnings
from pathlib import Path


def public_modules() -> list[str]:
    """``tiltlog`` and every module under it whose dotted name has no part starting with ``_``.

    (pdoc follows a package's ``__all__``, which names the API, not the submodules: they are listed here.)
    """
    import tiltlog

    names = [m.name for m in pkgutil.walk_packages(tiltlog.__path__, "tiltlog.")]
    return ["tiltlog"] + sorted(n for n in names if not any(part.startswith("_") for part in n.split(".")))


def build(output: Path) -> list[str]:
    """Write the HTML reference of :func:`public_modules` into ``output``; the warnings pdoc gave, one line each."""
    import pdoc
    import pdoc.render

    pdoc.render.configure(docformat="numpy", show_source=True, search=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # a package's spec also adds its submodules, which are listed again: one page each all the same
        warnings.filterwarnings("ignore", message="The module specification .* but a module with this name has")
        pdoc.pdoc(*public_modules(), output_directory=output)
    return [f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in caught]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=Path("docs/api"), help="directory (default docs/api)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's tiltlog, not an installed one
    t0 = time.perf_counter()
    problems = build(args.output)
    pages = sum(1 for _ in args.output.rglob("*.html"))
    for line in problems:
        print(f"build_api_docs: {line}", file=sys.stderr)
    seconds = time.perf_counter() - t0
    print(f"build_api_docs: {pages} pages in {args.output} in {seconds:.1f} s, {len(problems)} warning(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
