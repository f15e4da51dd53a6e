#version 3.7;
global_settings { assumed_gamma 1.0 }
background { rgb 0.117647 }
camera { perspective location <0,0,0> direction <0,0,3000> right <1920,0,0> up <0,1440,0> }
global_settings { ambient_light rgb 1 }
light_source { <150,100,0> rgb 1 }
sphere { <226.3181204835553,-158.1413421877682,852.20972869733896>, 22.78169532334746 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.500000 diffuse 0.500000 brilliance 1 } no_shadow }
sphere { <-45.709470913360938,116.6450216384266,948.84629634015755>, 20.010184665474501 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.500000 diffuse 0.500000 brilliance 1 } no_shadow }
sphere { <126.39019067846586,189.21689763795101,901.89313726502212>, 15.798521120233346 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.500000 diffuse 0.500000 brilliance 1 } no_shadow }
sphere { <34.101842527913952,-67.59056408954855,666.70992308308178>, 14.054457093654969 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.500000 diffuse 0.500000 brilliance 1 } no_shadow }
sphere { <239.59073417085378,106.15240142169546,843.70125310971446>, 15.968884722518691 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.500000 diffuse 0.500000 brilliance 1 } no_shadow }
sphere { <-53.249709824799261,39.942525591348158,875.60920336371646>, 18.870795578965257 pigment { rgb 0.82352941176470584 } finish { emission 0 ambient 0.500000 diffuse 0.500000 brilliance 1 } no_shadow }
