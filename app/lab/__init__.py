"""The live lab: one Session ticked in one loop thread, paced to wall time, with its UI and API."""
