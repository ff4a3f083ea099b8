# usvctl in one image: the per-boat daemon (`usvctl run`), the virtual leader (`usvctl leader`) and the
# simulator (`usv-sitl`). docker-compose.yml runs the seed-6 fleet from it.
#
#   docker build -t usvctl:local .
#
# BASE: any Debian-like image with python3 (>= 3.11) and its venv module. CI, which has no image
# registry, builds with --build-arg BASE=<a debootstrapped bookworm> and installs offline from a
# wheelhouse: --build-arg PIP_NO_INDEX=1 --build-arg PIP_FIND_LINKS=/src/wheels (see ci/compose-fleet.sh).
ARG BASE=python:3.12-slim
FROM ${BASE}

# pip reads these from the environment; unset (the default), the install is an ordinary online one
ARG PIP_NO_INDEX
ARG PIP_FIND_LINKS

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MAVLINK20=1 \
    MPLBACKEND=Agg \
    PATH=/opt/usvctl/bin:$PATH

COPY . /src
RUN python3 -m venv /opt/usvctl \
    && pip install --no-cache-dir /src \
    && mkdir -p /usr/share/usvctl \
    && cp -r /src/config /usr/share/usvctl/config \
    && rm -rf /src \
    && useradd --no-log-init --create-home --uid 10001 --user-group usv \
    && install -d -o usv -g usv /out

USER 10001:10001
WORKDIR /home/usv
# the fleet files, also for `docker run`: /usr/share/usvctl/config/fleets/seed-6-compose.yaml
CMD ["usvctl", "--help"]
