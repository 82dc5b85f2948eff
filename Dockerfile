# One image for every sar service; compose.yaml picks each service with its `command`.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# The Makefile's SYSTEM_PACKAGES with a compiler: PyGObject's build and GStreamer for the Reachy Mini
# daemon (the reachy-sim service), espeak-ng for the Reachy bridge's speech.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev \
        libcairo2-dev libgirepository1.0-dev pkg-config \
        gir1.2-gst-plugins-base-1.0 gstreamer1.0-plugins-base gstreamer1.0-plugins-good \
        espeak-ng \
    && rm -rf /var/lib/apt/lists/*

# Editable, so the services find the models in /app/hddl beside their code, as in a checkout.
COPY pyproject.toml README.md ./
COPY shared/ shared/
COPY services/ services/
COPY sar/ sar/
COPY hddl/ hddl/
RUN pip install -e ".[reachy-sim]" \
    && useradd --system --uid 10001 --home-dir /app sar \
    && mkdir /data \
    && chown sar /data

USER 10001
CMD ["python", "-m", "services.planner"]
