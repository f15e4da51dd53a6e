#version 3.7;
global_settings { assumed_gamma 1.0 }
background { rgb 0.117647 }
camera { perspective location <0,0,0> direction <0,0,3000> right <1920,0,0> up <0,1440,0> }
global_settings { ambient_light rgb 1 }
light_source { <60,-0,0> rgb 0.25 }
light_source { <-60,-0,0> rgb 0.25 }
light_source { <0,-60,0> rgb 0.25 }
light_source { <0,60,0> rgb 0.25 }
sphere { <194.80393047590493,136.68111462948559,726.5351980802418>, 18.695835887142305 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <-205.81078506928469,-145.5024681691261,753.85396125198235>, 18.930629232533835 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <87.685363075359334,61.255443734467761,911.78973077829221>, 18.084464610525849 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <173.97108446043691,-52.911882624808825,793.60318749418718>, 19.332179825038942 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <-10.669228995029474,-151.76789455452504,727.22778833102564>, 15.909261145668083 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <-34.463877592138047,13.921847385471363,883.20859286784662>, 15.511828826455725 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <140.46314505231155,23.211915839074013,883.59026428487255>, 21.015490297304353 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
sphere { <79.143997861681413,-64.55476020297634,689.09967524106116>, 13.966449063553847 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.300000 diffuse 0.700000 brilliance 1 } no_shadow }
