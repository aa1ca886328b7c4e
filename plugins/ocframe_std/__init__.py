"""ocframe's standard plugins, registered through entry points exactly like a third party's."""
