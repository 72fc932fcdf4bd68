"""The staleness gate of ``hapgen build``, ``hapgen run`` and ``hapgen check``: is
generated/ what the derivations, templates and backends produce, as recorded in
generated/MANIFEST.json?  (It lives here and not in codegen/generate.py: that file is a
source of every model, editing it makes generated/ stale.)"""
from __future__ import annotations

import json
import sys

from hapgen.codegen import generate
from hapgen.codegen.cli_args import CliError


def check_generated() -> list:
    """``generate.check()``, with an unreadable generated/MANIFEST.json (corrupt, truncated,
    edited) reported as the one problem instead of a traceback."""
    path = generate.GENERATED / generate.MANIFEST
    if path.exists():
        why = None
        try:
            manifest = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as err:
            why = f"not valid JSON ({err})"
        else:
            ms = manifest.get("models") if isinstance(manifest, dict) else None
            if not (isinstance(ms, dict) and isinstance(manifest.get("files", {}), dict)
                    and all(isinstance(m, dict) and isinstance(m.get("sources"), dict)
                            and isinstance(m.get("files"), dict) for m in ms.values())):
                why = 'not a manifest (it needs "models", each with "sources" and "files")'
        if why:
            return [generate.Problem("generated/" + generate.MANIFEST,
                                     f"{why}: run `hapgen regenerate`")]
    return generate.check()


def stale_gate(allow_stale: bool, what: str) -> None:
    """Refuse a stale or hand-edited generated/ (the fast check of ``hapgen check``) with a
    :class:`CliError` naming the files; ``allow_stale`` (--allow-stale) makes it a warning."""
    problems = check_generated()
    if not problems:
        return
    listing = "; ".join(map(str, problems[:5])) + (
        f"; and {len(problems) - 5} more" if len(problems) > 5 else "")
    if not allow_stale:
        raise CliError(f"generated/ is stale, {what} refused: {listing} (run `hapgen "
                       "regenerate`, or pass --allow-stale to use it as it is)")
    print(f"warning: generated/ is stale, {what} uses it as it is (--allow-stale): {listing}",
          file=sys.stderr)
