# The two commands of README: `make demo` and `make test`. Both set everything up from nothing.
SHELL := /bin/bash
.PHONY: setup build test demo clean

setup build:
	@tools/setup.sh

test: setup
	@tools/test.sh

demo: setup
	@tools/demo.sh

clean:
	rm -rf build install log .colcon
