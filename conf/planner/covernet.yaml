name: covernet
