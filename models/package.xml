<?xml version="1.0"?>
<package format="2">
  <name>highfive</name>
  <version>0.1.0</version>
  <description>The highfive mobile manipulator and its scenes.</description>
  <maintainer email="highfive@localhost">highfive</maintainer>
  <license>BSD-3-Clause</license>
</package>
