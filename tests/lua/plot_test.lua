-- timeout: 60
local T = require("iwm.test")
local plot = require("iwm.plot")

T.case("line chart", function()
  local dir = T.tmpdir()
  local x, y1, y2 = {}, {}, {}
  for i = 0, 50 do x[#x + 1] = i * 1000; y1[#y1 + 1] = 1 - math.exp(-i / 10); y2[#y2 + 1] = i / 50 end
  local p = plot.lines{path = dir .. "/s.svg", title = "success <rate>", xlabel = "env steps",
                       ylabel = "success", series = {{name = "vision", x = x, y = y1},
                                                     {name = "blind", x = x, y = y2}}}
  local svg = iwm.read_file(p)
  T.ok(svg:find("^<svg"), "svg header")
  local n = 0
  for _ in svg:gmatch("<polyline") do n = n + 1 end
  T.eq(n, 2)
  T.ok(svg:find("success &lt;rate&gt;"), "title escaped")
  T.ok(svg:find("50000"), "x tick labels")
  T.fails(function() plot.lines{path = dir .. "/x.svg", series = {{x = {1}, y = {1, 2}}}} end,
          "equal length")
  T.fails(function() plot.lines{path = dir .. "/x.svg", serie = {}} end, "unknown option 'serie'")
end)

T.case("bars, histogram, csv", function()
  local dir = T.tmpdir()
  local svg = iwm.read_file(plot.bars{path = dir .. "/b.svg", labels = {"00015", "00296"},
                                      values = {0.8, 0.35}})
  local n = 0
  for _ in svg:gmatch('<rect x=') do n = n + 1 end
  T.eq(n, 3, "two bars plus the frame")
  local vals = {}
  for i = 1, 1000 do vals[i] = (i % 100) / 10 end
  T.ok(iwm.read_file(plot.histogram{path = dir .. "/h.svg", values = vals, bins = 10}):find("<rect"))
  plot.write_csv(dir .. "/t.csv", {"id", "note", "value"}, {{"00015", 'a,"b"', 0.5}, {"00296", "", 1e-9}})
  T.eq(iwm.read_file(dir .. "/t.csv"), 'id,note,value\n00015,"a,""b""",0.5\n00296,,1e-09\n')
end)

T.run()
