"""One script per paper table or figure, each with main(cfg, ...) -> dict."""
