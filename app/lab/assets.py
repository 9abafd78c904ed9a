"""Where the landing page is (``static/``): the checkout's top-level folder, or in a wheel its
copy inside the ``app`` package, ``app/static`` (controller/assets.py says how, for the model)."""

from __future__ import annotations

from pathlib import Path

from controller.assets import data_folder

STATIC_DIR = data_folder(Path(__file__).resolve().parents[1], "static")
