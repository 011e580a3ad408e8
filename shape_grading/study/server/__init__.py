"""The browser study server, a small FastAPI application: ``app`` builds it from the routers of
``routers`` (pages, meshes, participant, admin), the ``dependencies`` they ask for and the
``models`` they take and give; ``service`` holds the study behind them (docs/running-a-study.md,
"How the server is built"). Nothing here imports FastAPI at package import.
"""
