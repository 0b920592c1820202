# One image for the API and the workers; docker-compose.yml picks the command.
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shapespectra ./shapespectra
COPY store ./store
COPY service ./service
COPY worker ./worker
RUN pip install ".[service]"
RUN useradd --create-home shapespectra
USER shapespectra
EXPOSE 8000
CMD ["uvicorn", "service.asgi:app", "--host", "0.0.0.0", "--port", "8000"]
