name: multipath
