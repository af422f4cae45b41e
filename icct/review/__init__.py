"""Reviewing a policy: the analyses a reviewer signs off on (``analysis``), what an edit
changed (``edits``), the tree picture (``picture``), plots (``plots``), the self-contained
HTML report (``report``) and the studio web app (``studio``).

Sits above ``verify`` and ``export``; matplotlib is imported when a plot is drawn and the
web stack (Starlette, uvicorn) only by ``icct.review.studio``.
"""
