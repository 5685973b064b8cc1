"""The committed ``openapi.yaml``, generated from the app: ``python -m service.openapi``."""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from service.api.factory import create_app
from service.settings import Settings

PATH = Path(__file__).resolve().parent.parent / "openapi.yaml"


def document() -> str:
    """The OpenAPI document of the app with default settings, as YAML."""
    return yaml.safe_dump(create_app(Settings()).openapi(), sort_keys=False, allow_unicode=True)


def main() -> int:
    """Write `PATH`; with ``--check``, exit 1 when it differs from the app instead."""
    text = document()
    if "--check" in sys.argv[1:]:
        return 0 if PATH.exists() and PATH.read_text() == text else 1
    PATH.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
