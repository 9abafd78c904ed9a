"""`pushlab serve`: the live lab in one process.

Threads: uvicorn (FastAPI + static/) in the main thread, because it owns the signals; viser on
its own port and threads; the lab loop thread that owns the simulation; the UI drawing
thread. SIGINT/SIGTERM stop uvicorn, then the loop (closing the current episode's .rrd, so
the file is complete) and viser, and the process exits 0.
"""

from __future__ import annotations

import logging
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.lab.config import LabConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServeConfig:
    """Where the lab listens, and the LabConfig settings `pushlab serve` exposes (their
    defaults are LabConfig's)."""

    host: str = "127.0.0.1"
    port: int = 8000  # FastAPI
    viser_port: int = 8080
    recordings_dir: str = LabConfig.recordings_dir
    method: str = LabConfig.method
    dsp_scaler: bool = LabConfig.dsp_scaler
    t_dsp_s: float = LabConfig.t_dsp_s
    max_recordings: int = LabConfig.max_recordings  # retention: the newest N lab recordings
    max_recordings_mb: float = LabConfig.max_recordings_mb  # ... holding at most this much
    whatif_nice: int = LabConfig.whatif_nice  # the what-if worker's nice level
    wholebody_hz: float = LabConfig.wholebody_hz  # the whole-body layer's rate


def serve(config: ServeConfig, announce: Any = None) -> int:
    """Run the lab until SIGINT/SIGTERM; returns 0 after a clean shutdown."""
    import uvicorn

    from app.lab import malloc

    # Before any thread starts: a server that runs for days, see app/lab/malloc.py.
    malloc.limit_arenas(2)

    from app.lab.api import create_app
    from app.lab.loop import Lab, settle_heap
    from app.lab.ui import LabUi

    lab = Lab(
        LabConfig(
            method=config.method,
            dsp_scaler=config.dsp_scaler,
            t_dsp_s=config.t_dsp_s,
            recordings_dir=config.recordings_dir,
            max_recordings=config.max_recordings,
            max_recordings_mb=config.max_recordings_mb,
            whatif_warm=True,  # the what-if worker ready before the first push
            whatif_nice=config.whatif_nice,
            wholebody_hz=config.wholebody_hz,
        )
    )
    ui: LabUi | None = None
    try:
        lab.start()
        api_url = f"http://{config.host}:{config.port}"
        ui = LabUi(lab, host=config.host, port=config.viser_port, api_url=api_url)
        ui.start()
        viser_url = f"http://{config.host}:{ui.port}/"
        app = create_app(lab, viser_url=viser_url)
        server = uvicorn.Server(
            uvicorn.Config(app, host=config.host, port=config.port, log_level="warning")
        )
        text = (
            f"pushlab live lab\n"
            f"  3D lab (viser):  {viser_url}\n"
            f"  landing page:    {api_url}/\n"
            f"  REST API docs:   {api_url}/docs\n"
            f"  recordings:      {Path(config.recordings_dir).resolve()}\n"
            f"Ctrl-C (or SIGTERM) stops the lab and closes the current recording."
        )
        (announce or log.info)(text)
        settle_heap()  # everything long-lived exists now (lab, viser, the app)
        # uvicorn restores the previous handlers on exit and re-raises the signal it caught;
        # these make that re-raise harmless so we get to close the recording and exit 0.
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda s, f: log.info("signal %d: shutting down", s))
        server.run()
    finally:
        if ui is not None:
            ui.stop()
        lab.stop()
        log.info("lab stopped; last recording %s", lab.recording_path)
    return 0
