#
# modalab services and clients on Debian 12 (docs/deploy.md).
#
#   docker build -f deploy/docker/Dockerfile -t modalab .        (from the repository root)
#   docker compose -f deploy/compose.yml up                       (builds it the same way)
#
# Two stages: `build` installs every build dependency with deploy/install-deps.sh and
# builds with the CMake preset; `runtime` has only the Debian packages that own the
# libraries the installed binaries link (deploy/docker/runtime-packages.sh works them
# out), fastdds-tools for fast-discovery-server, the binaries in /usr/local/bin and the
# QoS profiles in /usr/local/share/modalab/qos/, where the binaries look for them
# (<exe>/../share/modalab/qos/modalab.xml). The build context's build*/ trees are
# excluded by Dockerfile.dockerignore beside this file. Needs BuildKit (the default
# builder since Docker 23) for the ccache cache mount.

ARG DEBIAN_IMAGE=debian:bookworm

# ---------------------------------------------------------------------------- build
FROM ${DEBIAN_IMAGE} AS build
ENV DEBIAN_FRONTEND=noninteractive
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN bash /tmp/install-deps.sh && rm -rf /var/lib/apt/lists/*

WORKDIR /src
COPY . /src
# Extra configure arguments, e.g. --build-arg CMAKE_ARGS="-DMODALAB_BUILD_BENCH=OFF".
ARG CMAKE_ARGS=""
ENV CCACHE_DIR=/root/.cache/ccache
# A build tree copied in by a builder that ignores the .dockerignore would carry the
# host's CMakeCache.txt: start from a clean tree whatever the context held.
RUN --mount=type=cache,target=/root/.cache/ccache \
    rm -rf build \
 && cmake --preset default ${CMAKE_ARGS} \
 && cmake --build --preset default

# What the runtime stage takes: what the install rules install (every modalab binary, not
# the tests or benchmarks that share build/bin, and the QoS profiles; the test
# install_layout checks them), and the list of runtime packages the binaries need.
RUN cmake --install build --prefix /out \
 && strip --strip-debug /out/bin/* \
 && bash deploy/docker/runtime-packages.sh /out/bin/* > /out/runtime-packages.txt \
 && echo "runtime packages:" $(cat /out/runtime-packages.txt)

# -------------------------------------------------------------------------- runtime
FROM ${DEBIAN_IMAGE} AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY --from=build /out/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -q \
 && xargs -a /tmp/runtime-packages.txt apt-get install -y -q --no-install-recommends \
      fastdds-tools \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt

COPY --from=build /out/bin/ /usr/local/bin/
COPY --from=build /out/share/ /usr/local/share/

# Services run unprivileged; the store lives in /var/lib/modalab (a volume in compose).
RUN useradd --system --uid 10001 --home-dir /var/lib/modalab --create-home \
      --shell /usr/sbin/nologin modalab \
 && /usr/local/bin/modalab --version \
 && /usr/local/bin/modalab-ingestd --help > /dev/null \
 && /usr/local/bin/modalab-acquire --help > /dev/null
USER modalab
WORKDIR /var/lib/modalab
ENV MODALAB_STORE=/var/lib/modalab/modalab.db

# One image for every role: compose picks the command. Without one, the CLI's help.
CMD ["modalab", "--help"]
