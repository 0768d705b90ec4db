# One image for the coordinator and the Ray nodes.
#   docker build -f deploy/Dockerfile -t morphid:0.1.0 .
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1 MORPHID_HOME=/data/morphid
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 procps \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/morphid
COPY pyproject.toml README.md ./
COPY schemas ./schemas
COPY services ./services
COPY trainer ./trainer
COPY workers ./workers
# torch from the CPU index keeps the image small; GPU nodes can override TORCH_INDEX.
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
RUN pip install --extra-index-url "$TORCH_INDEX" .
RUN useradd --create-home --uid 1000 morphid && mkdir -p /data/morphid && chown -R morphid /data
USER morphid
EXPOSE 8000 6379 10001
# The coordinator; Ray nodes override the command with `ray start ...`.
CMD ["morphid", "serve", "--host", "0.0.0.0", "--port", "8000"]
