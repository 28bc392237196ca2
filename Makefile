# Top-level convenience targets; the studies themselves live in pipeline/.
.PHONY: demo test build
build:
	cargo build --release --workspace --bins
demo:
	$(MAKE) -C pipeline demo
test:
	cargo test --workspace
