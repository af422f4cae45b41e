"""The review studio: a local web app that edits a tree and re-verifies it after each edit.

``session`` holds the state (no web stack); ``server`` is the Starlette app and the uvicorn
server; ``static/`` the page (plain HTML, CSS and JS, no build step).
"""
