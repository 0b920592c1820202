"""The ASGI entry point for servers run from outside: ``uvicorn service.asgi:app``."""

from .main import create_app

app = create_app()
