"""``python -m hil view``: a live web view of a rig run in this process (``hil run --view``,
``hil rig --view``) or of a CAN log replayed (``hil view --log FILE``).

The run's frames reach the page through a bounded tap, a sampler thread and a hub that keeps
only the newest snapshot (:mod:`hil.view.sampler`); what the page shows is computed from the
frames (:mod:`hil.view.state`); the server is the standard library's (:mod:`hil.view.server`);
the page is ``static/`` (hand-written JavaScript, nothing fetched at run time).
"""
