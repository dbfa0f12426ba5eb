# Read by ctest after the GoogleTest tests are discovered (CMakeLists.txt, TEST_INCLUDE_FILES).
# The longest tests get a COST, so that `ctest -j` starts them first instead of ending the run
# on one of them alone with the other core idle: in the first ASan + UBSan run,
# Simd.CompositeKernelMatchesTheScalarMarcher (75 s of a 170 s suite, under load) started 188th
# of 221 and ran the last minute by itself. ctest ignores a name here that is no test (a renamed
# one): only the order suffers, never a result.
foreach(test IN ITEMS Simd.CompositeKernelMatchesTheScalarMarcher Viewer.ScreenshotMatchesTheHeadlessRenderOfEachRenderer
                      Viewer.TfFileUnderWindowLevelWarnsAndMatchesTheCli Cli.EveryExampleSceneRendersWithStats
                      Gl.ExampleScenesMatchTheCpu Viewer.SavedSceneRendersTheSameThroughTheCli Gl.RealBrainMatchesTheCpu)
  set_tests_properties(${test} PROPERTIES COST 1000)
endforeach()
