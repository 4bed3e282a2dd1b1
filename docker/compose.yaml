# F-16 SITL: plant <-> autopilot over MAVLink/UDP, a Rerun recorder as ground station, and
# published ports for an outside ground station (QGroundControl, MAVProxy) and Rerun viewers.
# Build and run from the repository root:
#   docker compose -p f16-sitl -f docker/compose.yaml up --build
# See docker/README.md.

x-f16-image: &f16-image
  image: f16-sitl:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true              # tini as PID 1: SIGTERM reaches Python, which flushes and closes
  restart: "no"

services:
  sitl:
    <<: *f16-image
    # trimmed at the paper's ATTITUDE-mode condition (900 m, 250 m/s), real time
    command: ["f16-sitl", "serve", "--listen", "0.0.0.0:4560",
              "--altitude-m", "900", "--airspeed-mps", "250", "--speed", "1"]
    expose:
      - "4560/udp"

  autopilot:
    <<: *f16-image
    # no default send targets (127.0.0.1:14550/14540 are empty in a container): serve the
    # ground stations that send to 14550 (the recorder, and outside ones through the port)
    command: ["f16-autopilot", "--sim", "sitl:4560", "--gcs", "none",
              "--gcs-listen", "0.0.0.0:14550"]
    depends_on:
      - sitl
    ports:
      - "14550:14550/udp"   # outside ground station: QGroundControl / MAVProxy to HOST:14550
    expose:
      - "14550/udp"

  recorder:
    <<: *f16-image
    command: ["f16-gcs", "record", "--connect", "autopilot:14550",
              "--out", "/data/flight.rrd", "--tlog", "/data/flight.tlog",
              "--serve", "--grpc-port", "9876", "--web-port", "9090"]
    depends_on:
      - autopilot
    stop_grace_period: 30s  # time to flush the recording and write the .rrd footer
    volumes:
      - flight-data:/data
    ports:
      - "9876:9876/tcp"     # Rerun gRPC: rerun rerun+http://HOST:9876/proxy
      - "9090:9090/tcp"     # Rerun web viewer: http://HOST:9090

volumes:
  flight-data: {}
