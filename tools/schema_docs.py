"""Write the documentation of every declared USD attribute in usd_schemas/schema.usda from its declaration in
rays_vfx.params (``Param.usd_doc``), then regenerate the generated schema files:

    .venv/bin/python tools/schema_docs.py

tests/pipeline/test_one_pipeline.py fails when the schema's documentation drifts from the declarations.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from rays_vfx import params

SCHEMAS = Path(__file__).parents[1] / "usd_schemas"
#: A doc string of a schema attribute: one-line or triple-quoted.
DOC = re.compile(r'doc = (""".*?"""|"(?:[^"\\]|\\.)*")', flags=re.S)


def documented(block: str, declared: params.Param) -> str:
    """An attribute's ``block`` of schema.usda with its declaration's documentation."""
    doc = declared.usd_doc().replace("\\", "\\\\").replace('"', '\\"')
    return DOC.sub(lambda _: f'doc = "{doc}"', block)


def main() -> None:
    path = SCHEMAS / "schema.usda"
    text = path.read_text()
    for declared in params.ALL:
        found = declared.usd and re.search(rf"^    (uniform )?\w+(\[\])? {re.escape(declared.usd)}\b", text, re.M)
        if not found:
            continue
        end = text.index("\n    )", found.start())
        text = text[: found.start()] + documented(text[found.start() : end], declared) + text[end:]
    path.write_text(text)
    subprocess.run([sys.executable, "-m", "pxr.Usd.usdGenSchema", "schema.usda", "."], cwd=SCHEMAS, check=True)


if __name__ == "__main__":
    main()
