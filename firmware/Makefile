# Placeholder until the firmware issue lands.
all:
	@echo "firmware: nothing to build yet"
