# The `redmotion` binary in a small image, for deploy/kubernetes (build from the repository root:
# docker build -f deploy/Dockerfile -t redmotion:latest .).
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p redmotion

FROM debian:bookworm-slim
COPY --from=build /src/target/release/redmotion /usr/local/bin/redmotion
ENTRYPOINT ["redmotion"]
